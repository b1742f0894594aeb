//! docs/outputs.md, the user's data: outputs that would overwrite or delete anything the
//! program did not write are refused (with the inputs unchanged byte for byte),
//! a replacement killed at any step leaves the old or the new fit under the
//! name, a second writer is refused, leftovers of killed runs are recovered, an
//! interrupted `simulate` resumes, and `eval` exits 2 on an incomplete report.
//! The commands run as the real binary.

use crate::common::{TempDir, bin, copy_tree, run, simulate, tree_bytes};
use std::path::{Path, PathBuf};
use std::process::Command;
use svbrdf_inspector::io::FormatError;
use svbrdf_inspector::io::maps_folder::{fit_json, read_fit, write_fit, write_fit_files};
use svbrdf_inspector::io::output::{FaultPlan, OutputKind, OutputOptions, prepare, recover};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A process id that no process has: a child that ran and was reaped.
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    assert!(!Path::new("/proc").join(pid.to_string()).exists());
    pid
}

/// A tiny simulated set shared by the tests of this file (copied per test).
fn set() -> &'static Path {
    static SET: std::sync::OnceLock<TempDir> = std::sync::OnceLock::new();
    SET.get_or_init(|| {
        let t = TempDir::new("safety-set");
        simulate(&t.path().join("set"), 2, 12, 5, 0.01, false);
        t
    })
    .path()
    .join("set")
    .leak()
}

fn copy_set(tag: &str) -> (TempDir, PathBuf) {
    let t = TempDir::new(tag);
    let dst = t.path().join("set");
    copy_tree(set(), &dst);
    (t, dst)
}

#[test]
fn fit_out_at_anything_not_ours_is_refused_and_the_inputs_stay() {
    let (_t, set) = copy_set("safety-refuse");
    let mat = set.join("mat0001");
    let gt_file = mat.join("fits/ground-truth/sigma.exr");
    let before = tree_bytes(&set);
    let cases: [(&Path, &str); 5] = [
        (&set, "test set with 2 material folders"),
        (&mat, "measurement files"),
        (&mat.join("fits"), "a folder of fits (1)"),
        (&gt_file, "maps folder"),
        (&mat.join("mat0001_pan.exr"), "a measurement file"),
    ];
    for (out, what) in cases {
        for method in ["reference", "learned"] {
            let (code, text) = run(&[
                "fit",
                "--method",
                method,
                "--material",
                s(&mat),
                "--out",
                s(out),
                "--force",
            ]);
            assert_ne!(code, 0, "fit --out {} must fail: {text}", out.display());
            assert!(
                text.contains("refusing to write") && text.contains(what),
                "fit --out {}: {text}",
                out.display()
            );
        }
    }
    // A folder of ours that is an input of the same command.
    let (code, text) = run(&[
        "fit",
        "--material",
        s(&mat),
        "--init",
        s(&mat.join("fits/ground-truth")),
        "--out",
        s(&mat.join("fits/ground-truth")),
        "--force",
    ]);
    assert_ne!(code, 0);
    assert!(text.contains("input of this command"), "{text}");
    // render, eval and convert over measurement files or into measurement folders.
    let gt = mat.join("fits/ground-truth");
    for args in [
        vec![
            "render",
            "--material",
            s(&mat),
            "--fit",
            s(&gt),
            "--image",
            "pan_cv01_il009_rot000",
            "--out",
            s(&mat.join("mat0001_pan.exr")),
            "--force",
        ],
        vec![
            "render",
            "--material",
            s(&mat),
            "--fit",
            s(&gt),
            "--light",
            "0,0,500",
            "--out",
            s(&mat.join("new.png")),
        ],
        vec![
            "render",
            "--material",
            s(&mat),
            "--fit",
            s(&gt),
            "--light",
            "0,0,500",
            "--out",
            s(&gt.join("new.png")),
        ],
        vec![
            "eval",
            "--set",
            s(&set),
            "--reference",
            "ground-truth",
            "--out",
            s(&mat.join("mat0001_calibration.mat")),
            "--force",
        ],
        vec![
            "eval",
            "--set",
            s(&set),
            "--out",
            s(&mat.join("report.json")),
        ],
        vec!["convert", s(&gt), s(&mat.join("copy.axf"))],
        vec!["convert", s(&gt), s(&gt.join("normal.exr")), "--force"],
    ] {
        let (code, text) = run(&args);
        assert_ne!(code, 0, "{args:?} must fail: {text}");
        assert!(text.contains("refusing to write"), "{args:?}: {text}");
    }
    assert!(
        tree_bytes(&set) == before,
        "a refused command changed the set"
    );
}

#[test]
fn our_own_output_is_replaced_only_with_force() {
    let (_t, set) = copy_set("safety-force");
    let mat = set.join("mat0001");
    let gt = mat.join("fits/ground-truth");
    let out = set.parent().unwrap().join("render.png");
    let render = |force: bool| {
        let mut a = vec![
            "render",
            "--material",
            s(&mat),
            "--fit",
            s(&gt),
            "--light",
            "0,0,500",
            "--out",
            s(&out),
        ];
        if force {
            a.push("--force");
        }
        run(&a)
    };
    let (code, text) = render(false);
    assert_eq!(code, 0, "{text}");
    let (code, text) = render(false);
    assert_ne!(code, 0);
    assert!(text.contains("pass --force"), "{text}");
    let (code, text) = render(true);
    assert_eq!(code, 0, "{text}");
    // A PNG of someone else's under that name is never replaced, --force or not.
    std::fs::write(&out, b"\x89PNG\r\n\x1a\nnot ours").unwrap();
    let (code, text) = render(true);
    assert_ne!(code, 0);
    assert!(text.contains("not written by this program"), "{text}");
    assert_eq!(std::fs::read(&out).unwrap(), b"\x89PNG\r\n\x1a\nnot ours");
    // A symbolic link at the output is never followed.
    let link = set.parent().unwrap().join("link.png");
    std::os::unix::fs::symlink(mat.join("mat0001_pan.exr"), &link).unwrap();
    let before = std::fs::read(mat.join("mat0001_pan.exr")).unwrap();
    let (code, text) = run(&[
        "render",
        "--material",
        s(&mat),
        "--fit",
        s(&gt),
        "--light",
        "0,0,500",
        "--out",
        s(&link),
        "--force",
    ]);
    assert_ne!(code, 0);
    assert!(text.contains("symbolic link"), "{text}");
    assert_eq!(std::fs::read(mat.join("mat0001_pan.exr")).unwrap(), before);
    // `..` below a folder that does not exist.
    let e = prepare(
        &set.join("nowhere/../../escape.png"),
        OutputKind::Image,
        &OutputOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains(".."), "{e}");
}

/// The three states a replacement can leave: the old fit, the new fit, or
/// (never allowed) something else.
fn which_fit(dir: &Path, old: f32, new: f32) -> &'static str {
    match read_fit(dir) {
        Ok((m, _)) if m.f0[0] == old => "old",
        Ok((m, _)) if m.f0[0] == new => "new",
        Ok(_) => "other",
        Err(_) => "unreadable",
    }
}

#[test]
fn a_replacement_killed_at_any_step_leaves_the_old_or_the_new_fit() {
    let (_t, set) = copy_set("safety-kill");
    let gt = set.join("mat0001/fits/ground-truth");
    let (maps, json) = read_fit(&gt).unwrap();
    let out = set.join("mat0001/fits/reference");
    let mut old = maps.clone();
    old.f0.fill(0.03);
    let mut new = maps.clone();
    new.f0.fill(0.07);
    let mut steps_seen = [0usize; 2];
    for (f, fallback) in [false, true].into_iter().enumerate() {
        for kill_after in 0..20 {
            let _ = std::fs::remove_dir_all(&out);
            write_fit(&out, &old, &json.producer).unwrap();
            let pid = dead_pid();
            let prepared =
                prepare(&out, OutputKind::MapsFolder, &OutputOptions::replace_own()).unwrap();
            let plan = FaultPlan {
                kill_after,
                fallback,
                pid,
            };
            let killed = prepared
                .replace_dir_killed(plan, |tmp| {
                    write_fit_files(tmp, &new, &mut fit_json(&new, &json.producer))
                })
                .unwrap();
            // Right after the kill, before any recovery: old or new, or (only in
            // the fallback's instant between two renames) missing with the old
            // one parked.
            let state = which_fit(&out, 0.03, 0.07);
            let parked = std::fs::read_dir(out.parent().unwrap())
                .unwrap()
                .flatten()
                .any(|e| e.file_name().to_string_lossy() == format!(".reference.old-{pid}"));
            assert!(
                state == "old" || state == "new" || (fallback && parked && !out.exists()),
                "kill after {kill_after} steps (fallback {fallback}): {state}"
            );
            // The next command recovers and says so.
            let notes = recover(&out).unwrap();
            let state = which_fit(&out, 0.03, 0.07);
            assert!(
                state == "old" || state == "new",
                "after recovery, kill after {kill_after} (fallback {fallback}): {state}"
            );
            let left: Vec<String> = std::fs::read_dir(out.parent().unwrap())
                .unwrap()
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| {
                    n.starts_with(".reference.") && !n.to_ascii_lowercase().ends_with(".lock")
                })
                .collect();
            assert!(left.is_empty(), "leftovers after recovery: {left:?}");
            if killed && kill_after > 0 {
                assert!(
                    !notes.is_empty(),
                    "recovery after a kill at step {kill_after} said nothing"
                );
            }
            if !killed {
                assert_eq!(state, "new");
                steps_seen[f] = kill_after;
                break;
            }
        }
    }
    // Both paths were stopped at every one of their steps.
    assert!(steps_seen[0] >= 6 && steps_seen[1] >= 7, "{steps_seen:?}");
}

#[test]
fn a_second_writer_is_refused_and_a_parked_fit_is_restored() {
    let (_t, set) = copy_set("safety-lock");
    let mat = set.join("mat0001");
    let out = mat.join("fits/reference");
    let first = prepare(&out, OutputKind::MapsFolder, &OutputOptions::replace_own()).unwrap();
    let e = prepare(&out, OutputKind::MapsFolder, &OutputOptions::replace_own()).unwrap_err();
    assert!(
        matches!(e, FormatError::OutputInUse { pid, .. } if pid == std::process::id()),
        "{e}"
    );
    // The real binary is refused too, before it fits anything.
    let (code, text) = run(&["fit", "--material", s(&mat), "--out", s(&out)]);
    assert_ne!(code, 0);
    assert!(
        text.contains(&format!("output in use by process {}", std::process::id())),
        "{text}"
    );
    drop(first);
    // A run killed between parking the old fit and moving the new one in: the
    // name is missing, the old fit sits in `.reference.old-PID`.
    let pid = dead_pid();
    let gt = mat.join("fits/ground-truth");
    copy_tree(&gt, &mat.join(format!("fits/.reference.old-{pid}")));
    copy_tree(&gt, &mat.join(format!("fits/.reference.tmp-{pid}")));
    std::fs::remove_file(mat.join(format!("fits/.reference.tmp-{pid}/fit.json"))).unwrap();
    let (code, text) = run(&["fit", "--material", s(&mat), "--out", s(&out)]);
    // The restored fit is ours: without --force the command stops there.
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("restored"), "{text}");
    assert!(text.contains("pass --force"), "{text}");
    assert_eq!(
        tree_bytes(&out),
        tree_bytes(&gt),
        "the parked fit must come back unchanged"
    );
    let left = std::fs::read_dir(mat.join("fits"))
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(&pid.to_string()))
        .count();
    assert_eq!(left, 0, "the dead run's temporary must be removed");
    // With --force the fit runs and replaces it.
    let (code, text) = run(&["fit", "--material", s(&mat), "--out", s(&out), "--force"]);
    assert_eq!(code, 0, "{text}");
    assert_eq!(read_fit(&out).unwrap().1.producer.method, "reference");
}

#[test]
fn an_interrupted_simulation_resumes_with_the_missing_materials() {
    let t = TempDir::new("safety-sim");
    let fresh = t.path().join("fresh");
    let args = |out: &Path| {
        vec![
            "simulate".to_string(),
            "--out".into(),
            s(out).into(),
            "--materials".into(),
            "3".into(),
            "--size".into(),
            "10".into(),
            "--no-lls".into(),
        ]
    };
    let a = args(&fresh);
    let (code, text) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{text}");
    // What a kill during the second material leaves: the first material, the
    // marker and a half-built temporary.
    let killed = t.path().join("killed");
    std::fs::create_dir_all(&killed).unwrap();
    copy_tree(&fresh.join("mat0001"), &killed.join("mat0001"));
    std::fs::copy(fresh.join("simulate.json"), killed.join("simulate.json")).unwrap();
    let pid = dead_pid();
    let half = killed.join(format!(".mat0002.tmp-{pid}"));
    std::fs::create_dir_all(&half).unwrap();
    std::fs::copy(
        fresh.join("mat0002/mat0002_calibration.mat"),
        half.join("mat0002_calibration.mat"),
    )
    .unwrap();
    let a = args(&killed);
    let (code, text) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("resuming: 1 of 3"), "{text}");
    assert!(text.contains(&format!(".mat0002.tmp-{pid}")), "{text}");
    assert!(
        tree_bytes(&killed) == tree_bytes(&fresh),
        "the resumed set differs from one made in one go"
    );
    // Other settings into the same folder are refused.
    let mut a = args(&killed);
    a.extend(["--seed".into(), "9".into()]);
    let (code, text) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_ne!(code, 0);
    assert!(text.contains("other settings"), "{text}");
    // And a folder of someone else's is refused outright.
    let theirs = t.path().join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::write(theirs.join("notes.txt"), b"mine").unwrap();
    let a = args(&theirs);
    let (code, text) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_ne!(code, 0);
    assert!(text.contains("refusing to write"), "{text}");
    assert_eq!(std::fs::read(theirs.join("notes.txt")).unwrap(), b"mine");
}

#[test]
fn eval_exits_2_when_a_fit_cannot_be_read_and_writes_whole_reports() {
    let (_t, set) = copy_set("safety-eval");
    let report = set.parent().unwrap().join("report.json");
    let (code, text) = run(&[
        "eval",
        "--set",
        s(&set),
        "--reference",
        "ground-truth",
        "--learned",
        "ground-truth",
        "--out",
        s(&report),
    ]);
    assert_eq!(code, 0, "{text}");
    for f in [
        "report.csv",
        "report.figure2.png",
        "report.figure2.svg",
        "report.figure3.png",
        "report.figure3.svg",
    ] {
        assert!(set.parent().unwrap().join(f).is_file(), "{f}");
    }
    // A damaged learned fit: the report is written, with the problem, and the
    // command says it is incomplete.
    let learned = set.join("mat0002/fits/learned");
    copy_tree(&set.join("mat0002/fits/ground-truth"), &learned);
    std::fs::write(learned.join("sigma.exr"), b"damaged").unwrap();
    let (code, text) = run(&[
        "eval",
        "--set",
        s(&set),
        "--reference",
        "ground-truth",
        "--out",
        s(&report),
        "--force",
    ]);
    assert_eq!(code, 2, "{text}");
    assert!(
        text.contains("incomplete") && text.contains("sigma.exr"),
        "{text}"
    );
}

#[test]
fn fit_json_sizes_must_be_physical() {
    let (_t, set) = copy_set("safety-mm");
    let gt = set.join("mat0001/fits/ground-truth");
    let text = std::fs::read_to_string(gt.join("fit.json")).unwrap();
    for bad in ["0.0", "1e39", "-3.0", "0.01"] {
        let t: String = text
            .lines()
            .map(|l| {
                if l.trim_start().starts_with("\"width_mm\"") {
                    format!("  \"width_mm\": {bad},\n")
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
        assert_ne!(t, text, "width_mm not found in fit.json");
        std::fs::write(gt.join("fit.json"), &t).unwrap();
        let e = read_fit(&gt).unwrap_err();
        assert!(
            e.to_string().contains("width_mm") && e.to_string().contains("fit.json"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn a_fit_killed_with_sigkill_at_any_moment_leaves_a_whole_fit() {
    let (_t, set) = copy_set("safety-sigkill");
    let mat = set.join("mat0001");
    let out = mat.join("fits/reference");
    copy_tree(&mat.join("fits/ground-truth"), &out);
    let args = ["fit", "--material", s(&mat), "--out", s(&out), "--force"];
    // How long a whole run takes, to spread the kills over it.
    let t = std::time::Instant::now();
    let (code, text) = run(&args);
    assert_eq!(code, 0, "{text}");
    let whole = t.elapsed();
    copy_tree(&mat.join("fits/ground-truth"), &out);
    let mut states = std::collections::BTreeMap::new();
    for k in 0..12u32 {
        let mut child = bin()
            .args(args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(whole * k / 10);
        let _ = child.kill();
        let _ = child.wait();
        let _ = recover(&out).unwrap();
        let method = read_fit(&out).map_or_else(
            |e| panic!("kill at {k}/10 of a run: {e}"),
            |(_, j)| j.producer.method,
        );
        assert!(
            method == "ground-truth" || method == "reference",
            "{method}"
        );
        *states.entry(method).or_insert(0) += 1;
        let left: Vec<String> = std::fs::read_dir(mat.join("fits"))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(".reference.") && !n.to_ascii_lowercase().ends_with(".lock"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
    }
    println!("after SIGKILL at 0-110 % of a {whole:?} run: {states:?}");
}

/// Unmounts a test's tmpfs on drop.
struct Unmount(PathBuf);

impl Drop for Unmount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_is_named_as_a_write_error_and_leaves_nothing() {
    let (t, set) = copy_set("safety-full");
    let mnt = t.path().join("full");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&mnt)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        println!("note: cannot mount a small tmpfs here (needs root); full-disk check skipped");
        return;
    }
    let _unmount = Unmount(mnt.clone());
    // Fill the file system but for a few kilobytes.
    let filler = vec![0u8; 4096];
    let mut f = std::fs::File::create(mnt.join("filler")).unwrap();
    let mut written = 0;
    while std::io::Write::write_all(&mut f, &filler).is_ok() && written < 1 << 20 {
        written += filler.len();
    }
    drop(f);
    let keep = std::fs::metadata(mnt.join("filler")).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(mnt.join("filler"))
        .unwrap()
        .set_len(keep.saturating_sub(6000))
        .unwrap();
    let gt = set.join("mat0001/fits/ground-truth");
    for out in [mnt.join("copy"), mnt.join("copy.axf")] {
        let (code, text) = run(&["convert", s(&gt), s(&out)]);
        assert_ne!(code, 0, "{text}");
        assert!(
            text.contains("No space left on device") && !text.contains("not a readable"),
            "{text}"
        );
        let left: Vec<_> = std::fs::read_dir(&mnt)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .filter(|n| n != "filler")
            .collect();
        assert!(left.is_empty(), "a failed write left {left:?}");
    }
}

/// Issue 28.3: the simulator's ground truth is the user's data. Neither `fit
/// --force` nor `convert --force` replaces `fits/ground-truth`, and `fit`
/// never writes a new fit under that name; the truth stays byte for byte.
#[test]
fn ground_truth_is_never_replaced_with_or_without_force() {
    let (_t, set) = copy_set("safety-gt");
    let mat = set.join("mat0001");
    let gt = mat.join("fits/ground-truth");
    let before = tree_bytes(&gt);
    let copy = mat.join("fits/truth-copy");
    copy_tree(&gt, &copy);
    for args in [
        vec!["fit", "--material", s(&mat), "--out", s(&gt), "--force"],
        vec!["fit", "--material", s(&mat), "--out", s(&gt)],
        vec![
            "fit",
            "--method",
            "learned",
            "--material",
            s(&mat),
            "--out",
            s(&gt),
            "--force",
        ],
        vec!["convert", s(&copy), s(&gt), "--force"],
    ] {
        let (code, text) = run(&args);
        assert_ne!(code, 0, "{args:?} must fail: {text}");
        assert!(text.contains("ground truth"), "{args:?}: {text}");
        assert!(text.contains("never"), "{args:?}: {text}");
    }
    assert!(tree_bytes(&gt) == before, "the ground truth changed");
    // Nor is a fit written under the name of a truth where none is yet.
    let other = set.join("mat0002");
    std::fs::remove_dir_all(other.join("fits/ground-truth")).unwrap();
    let (code, text) = run(&[
        "fit",
        "--material",
        s(&other),
        "--out",
        s(&other.join("fits/ground-truth")),
    ]);
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("never written there"), "{text}");
    assert!(!other.join("fits/ground-truth").exists());
}

/// Issue 31.7: simulate's resume takes only complete materials for done (a
/// file, an empty folder or a link under a material's name is refused, naming
/// it), a run killed while writing its first `simulate.json` does not block the
/// next one for good, and stale lock files are cleaned by the next reader.
#[test]
fn simulate_resume_checks_its_materials_and_its_own_leftovers() {
    let t = TempDir::new("safety-resume");
    let out = t.path().join("set");
    let args = |o: &Path| {
        vec![
            "simulate".to_string(),
            "--out".into(),
            o.display().to_string(),
            "--materials".into(),
            "2".into(),
            "--size".into(),
            "8".into(),
            "--no-lls".into(),
        ]
    };
    let go = |o: &Path| {
        let a = args(o);
        run(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (code, text) = go(&out);
    assert_eq!(code, 0, "{text}");
    let mat2 = out.join("mat0002");
    std::fs::remove_dir_all(&mat2).unwrap();
    for (make, says) in [
        (
            Box::new(|p: &Path| std::fs::write(p, b"x").unwrap()) as Box<dyn Fn(&Path)>,
            "a file of 1 bytes",
        ),
        (
            Box::new(|p: &Path| std::fs::create_dir(p).unwrap()),
            "an empty folder",
        ),
        (
            Box::new(|p: &Path| std::os::unix::fs::symlink("/tmp", p).unwrap()),
            "a symbolic link",
        ),
    ] {
        make(&mat2);
        let (code, text) = go(&out);
        assert_ne!(code, 0, "{text}");
        assert!(
            text.contains("mat0002")
                && text.contains(says)
                && text.contains("not a complete material"),
            "{text}"
        );
        crate::common::remove_any(&mat2);
    }
    let (code, text) = go(&out);
    assert_eq!(code, 0, "{text}");
    assert!(svbrdf_inspector::io::ubofab::is_material_dir(&mat2));
    // Killed while writing the first simulate.json: only its temporary is there.
    let fresh = t.path().join("fresh");
    std::fs::create_dir_all(&fresh).unwrap();
    let leftover = fresh.join(format!(".simulate.json.tmp-{}", dead_pid()));
    std::fs::write(&leftover, b"{").unwrap();
    let (code, text) = go(&fresh);
    assert_eq!(code, 0, "{text}");
    assert!(!leftover.exists(), "the dead run's temporary is removed");
    // A lock file nobody holds goes when the fits are next read.
    let lock = out.join("mat0001/fits/.reference.lock");
    std::fs::write(&lock, b"12345").unwrap();
    let _ = svbrdf_inspector::io::output::recover_fits(&out.join("mat0001"));
    assert!(!lock.exists(), "a stale lock file stays");
    // A temporary material folder of a killed simulate is no material to
    // listing, eval or batch.
    copy_tree(&out.join("mat0001"), &out.join(".mat0003.tmp-99999"));
    let listed = svbrdf_inspector::io::ubofab::list_materials(&out).unwrap();
    assert_eq!(listed.len(), 2, "{listed:?}");
}

/// Issue 28.10: `simulate.json` records the settings as JSON fields, and a set
/// written before (settings as one debug string) still resumes.
#[test]
fn simulate_json_holds_fields_and_old_sets_still_resume() {
    use svbrdf_inspector::sim::{SetSpec, simulate_set};
    let t = TempDir::new("safety-marker");
    let out = t.path().join("set");
    let spec = SetSpec {
        materials: 1,
        size: 8,
        ..SetSpec::default()
    };
    simulate_set(&out, &spec, &mut |_, _, _| true).unwrap();
    let marker = out.join("simulate.json");
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&marker).unwrap()).unwrap();
    assert_eq!(v["settings"]["truth"], "ward", "{v}");
    assert!(v["settings"]["noise"].is_number(), "{v}");
    assert!(v["settings"]["saturation"].is_null(), "{v}");
    v["settings"] = format!("{:?}", spec.settings).into();
    std::fs::write(&marker, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    let more = SetSpec {
        materials: 2,
        ..spec.clone()
    };
    // A legacy marker of other settings is still refused.
    let other = SetSpec {
        seed: spec.seed + 1,
        ..spec.clone()
    };
    assert!(simulate_set(&out, &other, &mut |_, _, _| true).is_err());
    let dirs = simulate_set(&out, &more, &mut |_, _, _| true).unwrap();
    assert_eq!(dirs.len(), 2);
}
