# MaterialX validate() on one .mtlx document with the standard libraries
# loaded; exits 1 where it fails or holds no material. Used by
# tests/suite/export.rs (pip install materialx).
import sys, MaterialX as mx
doc = mx.createDocument()
mx.readFromXmlFile(doc, sys.argv[1])
stdlib = mx.createDocument()
search = mx.getDefaultDataSearchPath()
libs = mx.loadLibraries(mx.getDefaultDataLibraryFolders(), search, stdlib)
doc.importLibrary(stdlib)
ok, msg = doc.validate()
print("MaterialX", mx.getVersionString(), "validate:", ok, msg)
mats = [m.getName() for m in doc.getMaterialNodes()]
print("materials:", mats)
sys.exit(0 if ok and mats else 1)
