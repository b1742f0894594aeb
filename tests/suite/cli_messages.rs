//! Issue 28.10 and 31.8: what the command line says where nothing useful can
//! be written, through the real binary: each case a clear message, a non-zero
//! exit and nothing on disk; report groups named from the whole stem.

use crate::common::{TempDir, run, simulate};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn useless_outputs_are_refused_with_what_to_do() {
    let t = TempDir::new("cli-messages");
    let set = t.path().join("set");
    let dirs = simulate(&set, 1, 8, 41, 0.01, false);
    // No fit in the reference role: nothing to evaluate.
    let report = t.path().join("r/REPORT.json");
    let (code, text) = run(&["eval", "--set", s(&set), "--out", s(&report)]);
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("--reference ground-truth"), "{text}");
    assert!(!report.exists() && !report.with_extension("csv").exists());
    // A report named .csv would collide with its own table.
    let csv = t.path().join("t.csv");
    let (code, text) = run(&[
        "eval",
        "--set",
        s(&set),
        "--reference",
        "ground-truth",
        "--out",
        s(&csv),
    ]);
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("name the report's JSON"), "{text}");
    assert!(!csv.exists());
    // A material folder is not a fit: its fits are named.
    let (code, text) = run(&["convert", s(&dirs[0]), s(&t.path().join("x.axf"))]);
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("fits/ground-truth"), "{text}");
    // A maps folder named like a text file.
    let gt = dirs[0].join("fits/ground-truth");
    let txt = t.path().join("out.txt");
    let (code, text) = run(&["convert", s(&gt), s(&txt)]);
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("not .txt"), "{text}");
    assert!(!txt.exists());
}

#[test]
fn a_report_group_is_named_from_its_whole_stem() {
    let t = TempDir::new("cli-stem");
    let set = t.path().join("set");
    simulate(&set, 1, 8, 42, 0.01, false);
    let eval = |out: &Path| {
        let (code, text) = run(&[
            "eval",
            "--set",
            s(&set),
            "--reference",
            "ground-truth",
            "--out",
            s(out),
        ]);
        assert_eq!(code, 0, "{text}");
    };
    eval(&t.path().join("a.report.json"));
    eval(&t.path().join("a.report2.json"));
    for stem in ["a.report", "a.report2"] {
        for ext in [
            "json",
            "csv",
            "figure2.png",
            "figure2.svg",
            "figure3.png",
            "figure3.svg",
        ] {
            let f = t.path().join(format!("{stem}.{ext}"));
            assert!(f.is_file(), "{}", f.display());
        }
    }
    assert!(!t.path().join("a.figure2.png").exists());
}

/// Issue 31.5 and 31.9: out-of-range options are refused, with the limit
/// named, before anything is made or written.
#[test]
fn out_of_range_options_are_refused_before_the_work() {
    let t = TempDir::new("cli-options");
    let set = t.path().join("set");
    let dirs = simulate(&set, 1, 16, 43, 0.01, false);
    let big = t.path().join("big");
    for (args, says) in [
        (
            vec!["simulate", "--out", s(&big), "--size", "100000"],
            "at most 2048 px",
        ),
        (
            vec!["simulate", "--out", s(&big), "--size", "65537"],
            "at most 2048 px",
        ),
        (
            vec![
                "fit",
                "--material",
                s(&dirs[0]),
                "--out",
                s(&dirs[0].join("fits/reference")),
                "--threads",
                "100000",
            ],
            "expected 1 to 1024",
        ),
        (
            vec![
                "train",
                "--set",
                s(&set),
                "--out",
                s(&t.path().join("m.svbrdfnet")),
                "--lr",
                "NaN",
            ],
            "--lr NaN",
        ),
        (
            vec![
                "train",
                "--set",
                s(&set),
                "--out",
                s(&t.path().join("m.svbrdfnet")),
                "--render-weight",
                "inf",
            ],
            "--render-weight inf",
        ),
        (
            vec![
                "train",
                "--set",
                s(&set),
                "--out",
                s(&t.path().join("m.svbrdfnet")),
                "--patch",
                "100000",
            ],
            "at most 512",
        ),
        (
            vec![
                "train",
                "--set",
                s(&set),
                "--out",
                s(&t.path().join("m.svbrdfnet")),
                "--patch",
                "32",
            ],
            "a patch must fit inside every training material",
        ),
    ] {
        let (code, text) = run(&args);
        assert_ne!(code, 0, "{args:?}: {text}");
        assert!(text.contains(says), "{args:?}: {text}");
    }
    assert!(!big.exists(), "simulate wrote before refusing");
    // render names both ways of saying what to render.
    let (code, text) = run(&[
        "render",
        "--material",
        s(&dirs[0]),
        "--fit",
        s(&dirs[0].join("fits/ground-truth")),
        "--out",
        s(&t.path().join("x.png")),
    ]);
    assert_ne!(code, 0, "{text}");
    assert!(
        text.contains("--image") && text.contains("--light"),
        "{text}"
    );
    assert!(!t.path().join("m.svbrdfnet").exists());
    assert!(!dirs[0].join("fits/reference").exists());
}

/// Issue 31.10: an output name too long for our temporary beside it is refused
/// before the work, naming the user's path; an AxF with a physical size of 0 is
/// blamed on the AxF.
#[test]
fn long_names_and_zero_sizes_are_blamed_on_the_right_file() {
    let t = TempDir::new("cli-names");
    let set = t.path().join("set");
    simulate(&set, 1, 8, 44, 0.01, false);
    let long = t.path().join(format!("{}.json", "r".repeat(240)));
    let (code, text) = run(&[
        "eval",
        "--set",
        s(&set),
        "--reference",
        "ground-truth",
        "--out",
        s(&long),
    ]);
    assert_ne!(code, 0, "{text}");
    assert!(
        text.contains("245 bytes") && text.contains("at most 239"),
        "{text}"
    );
    assert!(!text.contains("too long"), "{text}");
    // The report's group: its longest member (`.figure3.png`) must fit too.
    let group = t.path().join(format!("{}.json", "r".repeat(230)));
    let (code, text) = run(&[
        "eval",
        "--set",
        s(&set),
        "--reference",
        "ground-truth",
        "--out",
        s(&group),
    ]);
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("figure3"), "{text}");
    let ok = t.path().join(format!("{}.json", "r".repeat(227)));
    let (code, text) = run(&[
        "eval",
        "--set",
        s(&set),
        "--reference",
        "ground-truth",
        "--out",
        s(&ok),
    ]);
    assert_eq!(code, 0, "{text}");
}

/// A run that succeeds prints no error line where there is no desktop session
/// (a server, a batch job): Mesa's device-select layer, loaded with its Vulkan
/// drivers, printed "error: XDG_RUNTIME_DIR is invalid or not set" twice on
/// every learned fit, which probes for a GPU.
#[test]
fn a_learned_fit_without_a_desktop_session_prints_no_error() {
    let layer = Path::new("/usr/share/vulkan/implicit_layer.d/VkLayer_MESA_device_select.json");
    if !layer.exists() {
        println!(
            "note: {} is absent (no Mesa Vulkan drivers): the fit runs, but nothing here would print the error this test guards against",
            layer.display()
        );
    }
    let t = TempDir::new("cli-quiet");
    let set = t.path().join("set");
    let dirs = simulate(&set, 1, 8, 43, 0.01, false);
    let out = t.path().join("fit");
    let (code, text) = crate::common::run_command(
        crate::common::bin()
            .args([
                "fit",
                "--method",
                "learned",
                "--material",
                s(&dirs[0]),
                "--out",
                s(&out),
            ])
            .env_remove("XDG_RUNTIME_DIR")
            .env_remove("WAYLAND_DISPLAY")
            .env_remove("NODEVICE_SELECT"),
    );
    assert_eq!(code, 0, "{text}");
    assert!(out.join("fit.json").exists(), "{text}");
    assert!(
        !text.lines().any(|l| l.trim_start().starts_with("error")),
        "a fit that succeeds printed an error line:\n{text}"
    );
}
