# OpenUSD: opens one layer and runs every registered validator (the
# UsdValidation framework that usdchecker runs; it replaced the older
# ComplianceChecker); exits 1 on any error. Used by tests/suite/export.rs
# (pip install usd-core).
import sys
from pxr import Usd, UsdValidation
stage = Usd.Stage.Open(sys.argv[1])
print("opened", stage.GetRootLayer().identifier, "default prim", stage.GetDefaultPrim().GetPath())
reg = UsdValidation.ValidationRegistry()
validators = reg.GetOrLoadAllValidators()
ctx = UsdValidation.ValidationContext(validators)
found = ctx.Validate(stage)
print("validators:", len(validators), sorted(v.GetMetadata().name for v in validators))
bad = [e for e in found if e.GetType() == UsdValidation.ValidationErrorType.Error]
for e in found:
    print(e.GetType(), e.GetName(), e.GetMessage())
print("errors", len(bad), "all issues", len(found))
sys.exit(1 if bad else 0)
