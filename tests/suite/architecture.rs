//! The house rules, checked on the source (issue 17): the top-level modules form
//! layers in the order the `lib.rs` tour lists them, each importing only those
//! above it; no two source modules import each other, directly or round a
//! circle; the tour names every module. The binary's command line (`src/cli/`)
//! stands above all of them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first: the order of the `lib.rs` tour.
const LAYERS: [&str; 18] = [
    "model",
    "io",
    "sim",
    "rerender",
    "gpu",
    "fit",
    "learned",
    "metrics",
    "ranking",
    "eval",
    "eval_cache",
    "triage",
    "batch",
    "figures",
    "export",
    "demo",
    "bench",
    "ui",
];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The source without comments and without its unit tests.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => &text[..],
    };
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The module path of a source file (`src/io/axf.rs` -> `io::axf`).
fn module_of(src: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts.join("::")
}

/// Every path the code names that starts with `crate::` or `super::`, braces
/// expanded one level (`crate::io::{axf, fits::read_any_fit}`).
fn named_paths(code: &str) -> Vec<String> {
    let bytes = code.as_bytes();
    let mut out = Vec::new();
    let word = |b: u8| b.is_ascii_alphanumeric() || b == b'_';
    let mut i = 0;
    while i < bytes.len() {
        let rest = &bytes[i..];
        let starts = (rest.starts_with(b"crate::") || rest.starts_with(b"super::"))
            && (i == 0 || !word(bytes[i - 1]));
        if !starts {
            i += 1;
            continue;
        }
        let mut j = i;
        while j < bytes.len() && (word(bytes[j]) || bytes[j] == b':') {
            j += 1;
        }
        let head = code[i..j].trim_end_matches(':').to_string();
        if code[j..].starts_with('{') && code[i..j].ends_with("::") {
            let end = code[j..].find('}').map_or(code.len(), |k| j + k);
            for item in code[j + 1..end].split(',') {
                let item = item.split_whitespace().next().unwrap_or("");
                if !item.is_empty() && item != "self" {
                    out.push(format!("{head}::{item}"));
                }
            }
            out.push(head);
            i = end;
        } else {
            out.push(head);
            i = j;
        }
    }
    out
}

/// The longest module of `modules` that `path` (as named in module `current`)
/// lies in.
fn resolve(path: &str, current: &str, modules: &BTreeSet<String>) -> Option<String> {
    let mut segs: Vec<&str> = path.split("::").collect();
    let mut base: Vec<&str> = if current.is_empty() {
        Vec::new()
    } else {
        current.split("::").collect()
    };
    match segs.first() {
        Some(&"crate") => {
            base.clear();
            segs.remove(0);
        }
        Some(&"super") => {
            while segs.first() == Some(&"super") {
                base.pop();
                segs.remove(0);
            }
        }
        _ => return None,
    }
    (0..=segs.len()).rev().find_map(|k| {
        let mut m = base.clone();
        m.extend(&segs[..k]);
        let m = m.join("::");
        modules.contains(&m).then_some(m)
    })
}

/// module -> the modules it names (its ancestors left out: a child may use its
/// parent), plus parent -> child for every module (a parent contains it).
fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let modules: BTreeSet<String> = files
        .iter()
        .map(|f| module_of(&src, f))
        .filter(|m| !m.is_empty())
        .collect();
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let m = module_of(&src, f);
        if m.is_empty() {
            continue;
        }
        let deps = graph.entry(m.clone()).or_default();
        for p in named_paths(&code(f)) {
            if let Some(d) = resolve(&p, &m, &modules)
                && d != m
                && !m.starts_with(&format!("{d}::"))
            {
                deps.insert(d);
            }
        }
    }
    for m in &modules {
        if let Some((parent, _)) = m.rsplit_once("::") {
            graph
                .entry(parent.to_string())
                .or_default()
                .insert(m.clone());
        }
    }
    graph
}

/// The strongly connected components of more than one module (Tarjan).
fn circles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct State<'a> {
        graph: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on.insert(v);
        let graph = s.graph;
        for w in graph.get(v).into_iter().flatten() {
            let w = w.as_str();
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if s.on.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = State {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

#[test]
fn no_module_imports_round_a_circle() {
    let graph = module_graph();
    assert!(graph.len() > 40, "{} modules found", graph.len());
    let found = circles(&graph);
    assert!(found.is_empty(), "import circles: {found:?}");
    // The checker finds a circle where there is one.
    let mut planted = graph.clone();
    planted
        .entry("model::ward".into())
        .or_default()
        .insert("io::axf".into());
    planted
        .entry("io::axf".into())
        .or_default()
        .insert("model::ward".into());
    assert!(!circles(&planted).is_empty());
}

#[test]
fn every_layer_imports_only_the_layers_below_it() {
    let graph = module_graph();
    // The binary's command-line modules (`src/cli/`) sit above every layer.
    let rank = |m: &str| {
        let top = m.split("::").next().unwrap();
        if top == "cli" {
            return Some(LAYERS.len());
        }
        LAYERS.iter().position(|l| *l == top)
    };
    let mut wrong = Vec::new();
    for (m, deps) in &graph {
        let Some(r) = rank(m) else {
            panic!("module {m} is in no layer: add it to LAYERS and the lib.rs tour");
        };
        for d in deps {
            let rd = rank(d).unwrap_or(usize::MAX);
            if rd > r {
                wrong.push(format!("{m} imports {d}"));
            }
        }
    }
    assert!(wrong.is_empty(), "imports from a higher layer: {wrong:#?}");
}

#[test]
fn the_lib_tour_lists_every_module_in_layer_order() {
    let lib =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs")).unwrap();
    let tour: String = lib
        .lines()
        .filter(|l| l.starts_with("//!"))
        .collect::<Vec<_>>()
        .join("\n");
    let mut named = Vec::new();
    let mut rest = tour.as_str();
    while let Some(i) = rest.find("[`") {
        let after = &rest[i + 2..];
        let end = after.find("`]").unwrap();
        let name = &after[..end];
        if LAYERS.contains(&name) && !named.contains(&name) {
            named.push(name);
        }
        rest = &after[end..];
    }
    assert_eq!(named, LAYERS, "the tour's order");
    let declared: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';'))
        .collect();
    let mut sorted = LAYERS.to_vec();
    sorted.sort_unstable();
    assert_eq!(declared, sorted, "lib.rs declares these modules");
}

#[test]
fn paths_named_in_comments_exist() {
    // Comments and docs point newcomers at files (tests, sources, shaders):
    // the paths must be true.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    sources(&root.join("src"), &mut files);
    for e in std::fs::read_dir(root.join("shaders")).unwrap().flatten() {
        files.push(e.path());
    }
    files.push(root.join("README.md"));
    files.push(root.join("assets/models/README.md"));
    for e in std::fs::read_dir(root.join("docs")).unwrap().flatten() {
        files.push(e.path());
    }
    let (mut missing, mut checked) = (Vec::new(), 0);
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for prefix in ["tests/", "src/", "shaders/"] {
            for (i, _) in text.match_indices(prefix) {
                let before = if i > 0 { text.as_bytes()[i - 1] } else { b' ' };
                if before.is_ascii_alphanumeric() || b"/._-".contains(&before) {
                    continue;
                }
                let end = text[i..]
                    .find(|c: char| !(c.is_ascii_alphanumeric() || "/_.-".contains(c)))
                    .map_or(text.len(), |k| i + k);
                let p = text[i..end].trim_end_matches(['.', '/']);
                // Only file paths (with an extension) and folders we name.
                if p.len() > prefix.len() && p.contains('.') {
                    checked += 1;
                    if !root.join(p).exists() {
                        missing.push(format!("{}: {p}", f.display()));
                    }
                }
            }
        }
    }
    assert!(checked >= 10, "only {checked} paths found");
    assert!(missing.is_empty(), "paths that do not exist: {missing:#?}");
}

#[test]
fn no_source_file_is_over_600_lines_before_its_tests() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            let code = text.split("#[cfg(test)]\nmod tests").next().unwrap_or("");
            let n = code.lines().count();
            (n > 600).then(|| format!("{}: {n} lines", f.display()))
        })
        .collect();
    long.sort();
    assert!(long.is_empty(), "split these by responsibility: {long:#?}");
}

/// The functions of `code` with their lengths in lines: from the line that
/// opens `fn name` to the closing brace at the same indentation.
fn function_lengths(code: &str) -> Vec<(String, usize)> {
    let lines: Vec<&str> = code.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let indent = &l[..l.len() - t.len()];
        let t = t
            .trim_start_matches("pub(crate) ")
            .trim_start_matches("pub(super) ")
            .trim_start_matches("pub ")
            .trim_start_matches("const ")
            .trim_start_matches("unsafe ");
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let close = format!("{indent}}}");
        if let Some(j) = lines[i + 1..].iter().position(|m| *m == close) {
            out.push((name, j + 2));
        }
    }
    out
}

#[test]
fn no_function_is_over_150_lines_before_its_tests() {
    let planted = format!(
        "    pub fn long() {{\n{}    }}\n",
        "        x();\n".repeat(160)
    );
    assert_eq!(function_lengths(&planted), vec![("long".to_string(), 162)]);
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut long: Vec<String> = files
        .iter()
        .flat_map(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            let code = text.split("#[cfg(test)]\nmod tests").next().unwrap_or("");
            function_lengths(code)
                .into_iter()
                .filter(|(_, n)| *n > 150)
                .map(|(name, n)| format!("{}: fn {name}, {n} lines", f.display()))
                .collect::<Vec<_>>()
        })
        .collect();
    long.sort();
    assert!(long.is_empty(), "split these into named steps: {long:#?}");
}

/// GitHub's anchor of a Markdown heading: lower case, punctuation but `-` and
/// `_` dropped, spaces as `-`.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The references to `docs/PAGE.md#anchor` (and, inside docs/, to
/// `PAGE.md#anchor`) in `text` that do not resolve against `pages` (page name
/// to its headings' anchors).
fn unresolved_docs_references(
    text: &str,
    in_docs: bool,
    pages: &BTreeMap<String, BTreeSet<String>>,
) -> Vec<String> {
    let mut bad = Vec::new();
    for (i, _) in text.match_indices(".md") {
        let start = text[..i]
            .rfind(|c: char| !(c.is_ascii_alphanumeric() || "/_-".contains(c)))
            .map_or(0, |k| k + 1);
        let name = &text[start..i];
        let page = if let Some(p) = name.strip_prefix("docs/") {
            p
        } else if in_docs && !name.contains('/') {
            name
        } else {
            continue;
        };
        // `docs/PAGE.md` is how the docs name the form itself.
        if page.is_empty() || page == "PAGE" {
            continue;
        }
        let rest = &text[i + 3..];
        let anchor = rest.strip_prefix('#').map(|r| {
            let end = r
                .find(|c: char| !(c.is_ascii_alphanumeric() || "-_".contains(c)))
                .unwrap_or(r.len());
            &r[..end]
        });
        let Some(anchors) = pages.get(page) else {
            bad.push(format!("{name}.md (no such page)"));
            continue;
        };
        if let Some(a) = anchor
            && !anchors.contains(a)
        {
            bad.push(format!("{name}.md#{a} (no such heading)"));
        }
    }
    bad
}

/// Issue 32: the code cites the repository's own docs, never an outside
/// document: no "SPEC n" is left, and every `docs/PAGE.md#anchor` names a page
/// and a heading that exist (checked on a planted bad reference too).
#[test]
fn docs_references_resolve() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut pages = BTreeMap::new();
    for e in std::fs::read_dir(root.join("docs")).unwrap().flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "md") {
            let text = std::fs::read_to_string(&p).unwrap();
            let anchors: BTreeSet<String> = text
                .lines()
                .filter_map(|l| l.strip_prefix('#'))
                .map(|l| slug(l.trim_start_matches('#')))
                .collect();
            pages.insert(
                p.file_stem().unwrap().to_string_lossy().into_owned(),
                anchors,
            );
        }
    }
    assert!(pages.len() >= 6, "{pages:?}");
    // The check fails where it should.
    assert_eq!(
        unresolved_docs_references(
            "see docs/model.md#no-such-part and docs/nope.md",
            false,
            &pages
        )
        .len(),
        2
    );
    assert!(
        unresolved_docs_references("docs/model.md#measurement-model", false, &pages).is_empty()
    );
    let mut files = Vec::new();
    sources(&root.join("src"), &mut files);
    sources(&root.join("tests"), &mut files);
    files.retain(|f| f.extension().is_some_and(|x| x == "rs"));
    for e in std::fs::read_dir(root.join("shaders")).unwrap().flatten() {
        files.push(e.path());
    }
    files.push(root.join("README.md"));
    files.push(root.join("assets/models/README.md"));
    let docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    let (mut bad, mut checked) = (Vec::new(), 0);
    // This file plants bad references on purpose (above).
    files.retain(|f| !f.ends_with("architecture.rs"));
    for f in files.iter().chain(&docs) {
        let text = std::fs::read_to_string(f).unwrap();
        let in_docs = docs.contains(f);
        checked += text.matches(".md#").count();
        for b in unresolved_docs_references(&text, in_docs, &pages) {
            bad.push(format!("{}: {b}", f.display()));
        }
        // No outside spec is cited: "SPEC 3.4", or split over a comment's
        // lines ("SPEC" at a line's end, "//! 3.4" on the next).
        let spec = ["SP", "EC"].concat();
        for (i, _) in text.match_indices(&spec) {
            let before = if i > 0 { text.as_bytes()[i - 1] } else { b' ' };
            let rest = text[i + 4..]
                .trim_start_matches(|c: char| c.is_whitespace() || c == '/' || c == '!');
            if !before.is_ascii_alphanumeric()
                && before != b'_'
                && rest.starts_with(|c: char| c.is_ascii_digit())
            {
                let line = text[..i].matches('\n').count() + 1;
                bad.push(format!("{}:{line}: cites an outside spec", f.display()));
            }
        }
    }
    assert!(checked >= 50, "only {checked} anchored references found");
    assert!(bad.is_empty(), "unresolved docs references: {bad:#?}");
}

/// The fields of `code`'s structs whose type holds a background job
/// (`name: ... Job<...>`), and the text of its job lists: the bodies of
/// every `fn jobs`, `fn job` and `fn running_jobs`.
fn job_fields_and_lists(code: &str) -> (Vec<String>, String) {
    let mut fields = Vec::new();
    let mut in_struct = false;
    for l in code.lines() {
        let t = l.trim_start();
        if t.contains("struct ") && t.ends_with('{') {
            in_struct = true;
            continue;
        }
        if t == "}" {
            in_struct = false;
        }
        if !in_struct {
            continue;
        }
        let t = t
            .strip_prefix("pub(super) ")
            .or_else(|| t.strip_prefix("pub(in crate::ui::app) "))
            .or_else(|| t.strip_prefix("pub "))
            .unwrap_or(t);
        let Some((name, ty)) = t.split_once(": ") else {
            continue;
        };
        if !name.is_empty()
            && name.chars().all(|c| c.is_ascii_lowercase() || c == '_')
            && ty.contains("Job<")
            && ty.trim_end().ends_with(',')
        {
            fields.push(name.to_string());
        }
    }
    let lines: Vec<&str> = code.lines().collect();
    let mut lists = String::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let indent = &l[..l.len() - t.len()];
        let is_list = ["fn jobs(", "fn job(", "fn running_jobs("]
            .iter()
            .any(|f| t.contains(f));
        if !is_list {
            continue;
        }
        let close = format!("{indent}}}");
        let end = lines[i + 1..]
            .iter()
            .position(|m| *m == close)
            .map_or(lines.len(), |j| i + 1 + j);
        lists.push_str(&lines[i..end].join("\n"));
    }
    (fields, lists)
}

/// Every background job a window component holds is in a job list (its
/// component's `jobs()`, which the app's `running_jobs` registry chains), so
/// `busy()`, the status bar and Cancel see it; and `InspectorApp`, the
/// composition root, has no public field (tests and the binary use its
/// methods).
#[test]
fn every_window_job_is_in_the_registry_and_the_app_has_no_public_field() {
    // Planted: a job field no list names, and a public field.
    let planted = "struct S {\n    pub(super) sneaky_job: Option<Job<()>>,\n    shown_job: Option<Job<u8>>,\n}\nimpl S {\n    fn jobs(&self) -> X {\n        self.shown_job.as_ref()\n    }\n}\n";
    let (fields, lists) = job_fields_and_lists(planted);
    assert_eq!(fields, ["sneaky_job", "shown_job"]);
    let unlisted: Vec<_> = fields
        .iter()
        .filter(|f| !lists.contains(&format!(".{f}")))
        .collect();
    assert_eq!(unlisted, ["sneaky_job"]);

    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/ui");
    let mut files = Vec::new();
    sources(&dir, &mut files);
    let (mut all_fields, mut all_lists) = (Vec::new(), String::new());
    for f in &files {
        let (fields, lists) = job_fields_and_lists(&code(f));
        all_fields.extend(fields.into_iter().map(|n| (f.clone(), n)));
        all_lists.push_str(&lists);
    }
    assert!(
        all_fields.len() >= 10,
        "only {} job fields found",
        all_fields.len()
    );
    let unlisted: Vec<String> = all_fields
        .iter()
        .filter(|(_, n)| !all_lists.contains(&format!(".{n}")))
        .map(|(f, n)| format!("{}: {n}", f.display()))
        .collect();
    assert!(unlisted.is_empty(), "jobs no job list names: {unlisted:#?}");

    let app = std::fs::read_to_string(dir.join("app.rs")).unwrap();
    let body = app
        .split("pub struct InspectorApp {")
        .nth(1)
        .and_then(|b| b.split("\n}\n").next())
        .expect("InspectorApp's fields");
    let public: Vec<&str> = body
        .lines()
        .filter(|l| l.trim_start().starts_with("pub "))
        .collect();
    assert!(
        public.is_empty(),
        "InspectorApp's public fields: {public:#?}"
    );
    let fields = body
        .lines()
        .filter(|l| l.starts_with("    ") && !l.trim_start().starts_with("//") && l.contains(": "))
        .count();
    println!("InspectorApp: {fields} fields");
}
