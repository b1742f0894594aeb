//! Issue 19: a set's fits in shards and their evaluation merged, as the real
//! binary runs them: shards together equal one process, a rerun skips fits
//! whose inputs are unchanged, a killed batch resumes without refitting what
//! finished, one failing material does not stop the others (exit 2), the
//! merged report equals one `eval` of the whole set byte for byte, and the
//! generated Slurm script runs on a real single-node cluster where `.ci/run`
//! started one (`.ci/slurm-up`; elsewhere its commands run one after another).

use crate::common::{TempDir, bin, copy_tree, run, simulate};
use std::path::{Path, PathBuf};
use std::process::Command;
use svbrdf_inspector::io::maps_folder::read_fit;

fn ok(args: &[&str]) -> String {
    let (code, text) = run(args);
    assert_eq!(code, 0, "{args:?}:\n{text}");
    text
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn materials(set: &Path) -> Vec<PathBuf> {
    svbrdf_inspector::io::ubofab::list_materials(set).unwrap()
}

fn fit_json(set: &Path, m: &str, method: &str) -> Vec<u8> {
    std::fs::read(set.join(m).join("fits").join(method).join("fit.json")).unwrap()
}

/// The maps of a fit folder, byte for byte (`fit.json` records times, and
/// invalid pixels hold NaN, which no `==` on values equals).
fn maps_bytes(fit: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let files: Vec<_> = crate::common::tree_bytes(fit)
        .into_iter()
        .filter(|(p, _)| p.extension().is_some_and(|e| e == "exr"))
        .collect();
    assert!(files.len() >= 7, "{}: {} maps", fit.display(), files.len());
    files
}

/// The report files `eval` writes beside `report`, with their bytes.
fn report_bytes(report: &Path) -> Vec<(String, Vec<u8>)> {
    [
        "json",
        "csv",
        "figure2.png",
        "figure2.svg",
        "figure3.png",
        "figure3.svg",
    ]
    .iter()
    .map(|ext| {
        let p = report.with_extension(ext);
        let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        ((*ext).to_string(), bytes)
    })
    .collect()
}

#[test]
fn shards_equal_one_process_and_a_rerun_fits_only_what_changed() {
    let tmp = TempDir::new("batch-shards");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    simulate(&a, 4, 16, 19, 0.01, false);
    copy_tree(&a, &b);
    let first = ok(&["batch", "fit", "--set", s(&a), "--shard", "1/2"]);
    assert!(
        first.contains("mat0001: fitted") && first.contains("mat0003: fitted"),
        "{first}"
    );
    assert!(
        !first.contains("mat0002"),
        "shard 1/2 holds mat0001 and mat0003: {first}"
    );
    ok(&["batch", "fit", "--set", s(&a), "--shard", "2/2"]);
    ok(&["batch", "fit", "--set", s(&b)]);
    for (ma, mb) in materials(&a).iter().zip(materials(&b).iter()) {
        assert_eq!(
            maps_bytes(&ma.join("fits/reference")),
            maps_bytes(&mb.join("fits/reference")),
            "{}: the shard's fit differs from one process's",
            ma.display()
        );
    }

    // A rerun finds every fit current and writes nothing.
    let before: Vec<Vec<u8>> = ["mat0001", "mat0003"]
        .iter()
        .map(|m| fit_json(&a, m, "reference"))
        .collect();
    let t = std::time::Instant::now();
    let again = ok(&["batch", "fit", "--set", s(&a), "--shard", "1/2"]);
    println!(
        "rerun of a finished shard: {:.2} s",
        t.elapsed().as_secs_f64()
    );
    assert!(
        again.contains("0 fitted, 2 current (skipped), 0 failed"),
        "{again}"
    );
    for (m, old) in ["mat0001", "mat0003"].iter().zip(&before) {
        assert_eq!(&fit_json(&a, m, "reference"), old, "{m} was rewritten");
    }

    // A changed input refits that material only, and says why.
    let info = a.join("mat0001/mat0001.txt");
    let text = std::fs::read(&info).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&info, &text).unwrap();
    let changed = ok(&["batch", "fit", "--set", s(&a), "--shard", "1/2"]);
    assert!(
        changed.contains("mat0001: fitted")
            && changed.contains("inputs changed since: mat0001.txt"),
        "{changed}"
    );
    assert!(changed.contains("mat0003: current, skipped"), "{changed}");

    // A damaged material fails, the others go on, and the exit status is 2.
    let pan = b.join("mat0003/mat0003_pan.exr");
    let bytes = std::fs::read(&pan).unwrap();
    std::fs::write(&pan, &bytes[..bytes.len() / 3]).unwrap();
    std::fs::remove_dir_all(b.join("mat0004/fits/reference")).unwrap();
    let (code, text) = run(&["batch", "fit", "--set", s(&b)]);
    assert_eq!(code, 2, "{text}");
    assert!(
        text.contains("mat0003: FAILED") && text.contains("mat0003_pan.exr"),
        "{text}"
    );
    assert!(
        text.contains("mat0004: fitted in"),
        "the material after the failure: {text}"
    );
    assert!(text.contains("2 current (skipped), 1 failed"), "{text}");
    assert!(b.join("mat0004/fits/reference/fit.json").is_file());
}

#[test]
fn a_killed_batch_resumes_without_refitting_finished_materials() {
    let tmp = TempDir::new("batch-kill");
    let set = tmp.path().join("set");
    simulate(&set, 3, 48, 7, 0.01, false);
    let mut child = bin()
        .args(["batch", "fit", "--set", s(&set), "--threads", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first = set.join("mat0001/fits/reference/fit.json");
    let t = std::time::Instant::now();
    while !first.is_file() && t.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(first.is_file(), "the first material's fit never landed");
    let done_before: Vec<bool> = materials(&set)
        .iter()
        .map(|m| m.join("fits/reference/fit.json").is_file())
        .collect();
    assert!(
        !done_before.iter().all(|d| *d),
        "the batch finished before it was killed; use a larger material"
    );
    let old = fit_json(&set, "mat0001", "reference");
    let t = std::time::Instant::now();
    let text = ok(&["batch", "fit", "--set", s(&set), "--threads", "1"]);
    println!(
        "resumed after SIGKILL in {:.2} s: {}",
        t.elapsed().as_secs_f64(),
        text.lines().last().unwrap_or("")
    );
    assert!(text.contains("mat0001: current, skipped"), "{text}");
    assert_eq!(fit_json(&set, "mat0001", "reference"), old);
    for m in materials(&set) {
        read_fit(&m.join("fits/reference")).unwrap();
        let fits = std::fs::read_dir(m.join("fits")).unwrap();
        for e in fits.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            assert!(
                !n.starts_with('.') || Path::new(&n).extension().is_some_and(|x| x == "lock"),
                "leftover {n} in {}",
                m.display()
            );
        }
    }
}

/// Fits both roles of `set` in one process.
fn fit_set(set: &Path) {
    ok(&["batch", "fit", "--set", s(set)]);
    ok(&["batch", "fit", "--set", s(set), "--method", "learned"]);
}

#[test]
fn merged_shards_equal_one_eval_of_the_whole_set() {
    let tmp = TempDir::new("batch-merge");
    let set = tmp.path().join("set");
    simulate(&set, 5, 16, 23, 0.01, false);
    fit_set(&set);
    let whole = tmp.path().join("whole/REPORT.json");
    ok(&["eval", "--set", s(&set), "--out", s(&whole)]);
    let parts: Vec<PathBuf> = (1..=3)
        .map(|k| {
            let p = tmp.path().join(format!("part-{k}.json"));
            let shard = format!("{k}/3");
            ok(&["eval", "--set", s(&set), "--shard", &shard, "--out", s(&p)]);
            p
        })
        .collect();
    let merged = tmp.path().join("merged/REPORT.json");
    let mut args = vec!["eval", "--merge"];
    args.extend(parts.iter().map(|p| s(p)));
    args.extend(["--out", s(&merged)]);
    ok(&args);
    let (w, m) = (report_bytes(&whole), report_bytes(&merged));
    for ((ext, wb), (_, mb)) in w.iter().zip(&m) {
        assert!(wb == mb, "REPORT.{ext} of the merge differs from one eval");
    }
    let report: svbrdf_inspector::eval::Report =
        serde_json::from_slice(&std::fs::read(&merged).unwrap()).unwrap();
    assert_eq!(report.materials.len(), 5);
    assert!(
        report
            .materials
            .iter()
            .all(|m| m.mad.contains_key("learned_reference"))
    );

    // Parts that do not make a whole are refused, naming what is wrong.
    let bad = tmp.path().join("bad/REPORT.json");
    let (code, text) = run(&[
        "eval",
        "--merge",
        s(&parts[0]),
        s(&parts[2]),
        "--out",
        s(&bad),
    ]);
    assert_ne!(code, 0);
    assert!(text.contains("shard 2/3 is missing"), "{text}");
    let (code, text) = run(&[
        "eval",
        "--merge",
        s(&parts[0]),
        s(&parts[1]),
        s(&parts[1]),
        s(&parts[2]),
        "--out",
        s(&bad),
    ]);
    assert_ne!(code, 0);
    assert!(text.contains("shard 2/3 is also in"), "{text}");
    assert!(!bad.exists());
}

/// Whether a Slurm cluster answers here (`.ci/slurm-up` started one).
fn slurm_up() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .is_ok_and(|o| {
            o.status.success()
                && String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .any(|l| ["idle", "mixed", "allocated"].contains(&l.trim()))
        })
}

/// Waits until Slurm no longer lists `jobs`; returns each job's final state.
fn wait_for_jobs(jobs: &[&str], limit: std::time::Duration) -> Vec<String> {
    let t = std::time::Instant::now();
    loop {
        let out = Command::new("squeue")
            .args(["-h", "-j", &jobs.join(","), "-o", "%i %T"])
            .output()
            .unwrap();
        let listed = String::from_utf8_lossy(&out.stdout).trim().to_string();
        if listed.is_empty() {
            break;
        }
        assert!(t.elapsed() < limit, "Slurm jobs still queued: {listed}");
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    jobs.iter()
        .map(|j| {
            let out = Command::new("scontrol")
                .args(["show", "job", j])
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout).into_owned();
            text.split_whitespace()
                .filter_map(|w| w.strip_prefix("JobState="))
                .map(str::to_string)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

#[test]
fn the_slurm_job_array_fits_and_evaluates_the_set() {
    let tmp = TempDir::new("batch-slurm");
    let set = tmp.path().join("set");
    simulate(&set, 4, 16, 31, 0.01, false);
    let single = tmp.path().join("single");
    copy_tree(&set, &single);
    ok(&["batch", "fit", "--set", s(&single)]);
    let single_report = tmp.path().join("single-report/REPORT.json");
    ok(&["eval", "--set", s(&single), "--out", s(&single_report)]);

    let report = tmp.path().join("report/REPORT.json");
    let script = ok(&[
        "batch",
        "slurm",
        "--set",
        s(&set),
        "--method",
        "reference",
        "--shards",
        "2",
        "--cpus",
        "1",
        "--mem",
        "1",
        "--time",
        "00:10:00",
        "--out",
        s(&report),
    ]);
    assert!(
        script.contains("--array=1-2") && script.contains("afterok"),
        "{script}"
    );
    let script_path = tmp.path().join("submit.sh");
    std::fs::write(&script_path, &script).unwrap();
    let required = std::env::var_os("SVBRDF_SLURM_REQUIRED").is_some();
    if slurm_up() {
        let t = std::time::Instant::now();
        let out = Command::new("bash").arg(&script_path).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // "submitted: fits A (array 1-2), merge B (after A)"
        let words: Vec<&str> = text.split_whitespace().collect();
        let id_after = |w: &str| {
            let k = words.iter().position(|x| *x == w).unwrap();
            words[k + 1].trim_matches(',').to_string()
        };
        let (array, merge) = (id_after("fits"), id_after("merge"));
        let states = wait_for_jobs(&[&array, &merge], std::time::Duration::from_mins(5));
        let logs = crate::common::tree_bytes(&report.with_file_name("REPORT.parts"));
        let mut log_text = String::new();
        for (p, b) in logs
            .iter()
            .filter(|(p, _)| p.extension().is_some_and(|e| e == "log"))
        {
            log_text.push_str("--- ");
            log_text.push_str(&p.display().to_string());
            log_text.push('\n');
            log_text.push_str(&String::from_utf8_lossy(b));
        }
        println!(
            "Slurm: fit array job {array} and merge job {merge} ({states:?}) in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        assert!(
            states
                .iter()
                .all(|s| s.split(',').all(|t| t == "COMPLETED")),
            "{states:?}\n{log_text}"
        );
    } else {
        assert!(
            !required,
            "SVBRDF_SLURM_REQUIRED is set but no Slurm cluster answers (sinfo)"
        );
        eprintln!(
            "note: no Slurm cluster answers here (bash .ci/slurm-up starts one); running the script's commands one after another instead"
        );
        let parts = report.with_file_name("REPORT.parts");
        std::fs::create_dir_all(&parts).unwrap();
        let mut merge = vec!["eval".to_string(), "--merge".to_string()];
        for k in 1..=2 {
            let shard = format!("{k}/2");
            let part = parts.join(format!("part-{k}.json"));
            ok(&[
                "batch",
                "fit",
                "--set",
                s(&set),
                "--method",
                "reference",
                "--shard",
                &shard,
            ]);
            ok(&[
                "eval",
                "--set",
                s(&set),
                "--shard",
                &shard,
                "--force",
                "--out",
                s(&part),
            ]);
            merge.push(s(&part).to_string());
        }
        merge.extend(["--force".into(), "--out".into(), s(&report).into()]);
        ok(&merge.iter().map(String::as_str).collect::<Vec<_>>());
    }
    for (m, n) in materials(&set).iter().zip(materials(&single).iter()) {
        assert_eq!(
            maps_bytes(&m.join("fits/reference")),
            maps_bytes(&n.join("fits/reference")),
            "{}: the job's fit differs from one process's",
            m.display()
        );
    }
    // The reports name their set, which differs; the numbers must not.
    let read = |p: &Path| -> svbrdf_inspector::eval::Report {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let (job, one) = (read(&report), read(&single_report));
    assert_eq!(job.materials, one.materials);
    assert_eq!(
        std::fs::read(report.with_extension("csv")).unwrap(),
        std::fs::read(single_report.with_extension("csv")).unwrap()
    );
}

/// Issue 31.2: a set path full of shell syntax (`$()`, backticks, both quotes,
/// spaces, a newline) is only ever a word. The generated script runs with a stub
/// `sbatch` that runs each job script with its arguments, as Slurm does, and a
/// stub program that records its arguments: nothing in the path is executed,
/// and every command gets the set, the parts folder and the report exactly.
#[test]
fn the_slurm_script_runs_no_path_as_code() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = TempDir::new("batch-slurm-hostile");
    let bin_dir = tmp.path().join("bin");
    std::fs::create_dir_all(&bin_dir).unwrap();
    let executable = |p: &Path, text: &str| {
        std::fs::write(p, text).unwrap();
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755)).unwrap();
    };
    // Skips sbatch's options, reads nothing from stdin but drains it, runs the
    // job script with its arguments once (task 1) and prints a job id.
    executable(
        &bin_dir.join("sbatch"),
        r#"#!/usr/bin/env bash
while [ $# -gt 0 ]; do case "$1" in --*) shift ;; *) break ;; esac; done
[ $# -gt 0 ] || { echo "stub sbatch: no job script file given" >&2; exit 1; }
script=$1; shift
cat >/dev/null
SLURM_ARRAY_TASK_ID=1 bash "$script" "$@" >>"$STUB_LOG" 2>&1
echo "$((RANDOM + 1000));cluster"
"#,
    );
    let prog = bin_dir.join("prog");
    executable(
        &prog,
        "#!/usr/bin/env bash\nprintf '%s\\0' \"$@\" >>\"$ARGS_LOG\"\nprintf '\\1\\0' >>\"$ARGS_LOG\"\n",
    );
    let hostile = "x$(touch PWNED)`touch PWNED2` \"q\" 'a' ;touch PWNED3\nb";
    let set = tmp.path().join(hostile);
    std::fs::create_dir_all(&set).unwrap();
    let report = set.join("REPORT.json");
    let script = svbrdf_inspector::batch::slurm_script(&svbrdf_inspector::batch::SlurmJob {
        program: prog.clone(),
        set: set.clone(),
        method: "reference".into(),
        model: Some(set.join("m $(touch PWNED4).svbrdfnet")),
        hold_out: Some("every:4".into()),
        shards: 2,
        time: "00:10:00".into(),
        cpus: 1,
        mem_gib: 1,
        report: report.clone(),
    });
    let submit = tmp.path().join("submit.sh");
    std::fs::write(&submit, &script).unwrap();
    let (args_log, stub_log) = (tmp.path().join("args"), tmp.path().join("stub.log"));
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let out = Command::new("bash")
        .arg(&submit)
        .current_dir(tmp.path())
        .env("PATH", path)
        .env("ARGS_LOG", &args_log)
        .env("STUB_LOG", &stub_log)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let log = std::fs::read_to_string(&stub_log).unwrap_or_default();
    assert!(
        out.status.success(),
        "{}{}\n{log}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // Nothing ran: no file made by the path's commands, here or in the set.
    for name in ["PWNED", "PWNED2", "PWNED3", "PWNED4"] {
        for dir in [tmp.path(), set.as_path(), Path::new(".")] {
            assert!(!dir.join(name).exists(), "{name} in {}", dir.display());
        }
    }
    // Three commands (fit, eval of the shard, merge), each with the exact paths.
    let raw = std::fs::read(&args_log).unwrap();
    let calls: Vec<Vec<String>> = raw
        .split(|&b| b == 0)
        .map(|w| String::from_utf8(w.to_vec()).unwrap())
        .collect::<Vec<_>>()
        .split(|w| w == "\u{1}")
        .filter(|c| c.iter().any(|w| !w.is_empty()))
        .map(<[String]>::to_vec)
        .collect();
    assert_eq!(calls.len(), 3, "{calls:?}\n{log}");
    let after = |c: &[String], flag: &str| -> String {
        let k = c.iter().position(|w| w == flag).unwrap_or_else(|| {
            panic!("{flag} missing in {c:?}");
        });
        c[k + 1].clone()
    };
    let set_s = set.display().to_string();
    assert_eq!(calls[0][..2], ["batch".to_string(), "fit".to_string()]);
    assert_eq!(after(&calls[0], "--set"), set_s);
    assert_eq!(
        after(&calls[0], "--model"),
        set.join("m $(touch PWNED4).svbrdfnet")
            .display()
            .to_string()
    );
    assert_eq!(after(&calls[0], "--shard"), "1/2");
    assert_eq!(after(&calls[0], "--hold-out"), "every:4");
    assert_eq!(after(&calls[1], "--set"), set_s);
    let parts = set.join("REPORT.parts");
    assert_eq!(
        after(&calls[1], "--out"),
        parts.join("part-1.json").display().to_string()
    );
    assert_eq!(after(&calls[2], "--out"), report.display().to_string());
    // The merge's glob matched nothing (no part was written by the stub), so bash
    // passes the pattern itself, under the exact parts folder.
    assert_eq!(
        after(&calls[2], "--merge"),
        format!("{}/part-*.json", parts.display())
    );
    assert!(parts.is_dir(), "the parts folder at the exact path");
}

/// Issue 31.10: parts made with a relative and with an absolute `--set` of the
/// same folder merge, and the merge runs from another working directory.
#[test]
fn parts_of_one_set_merge_however_it_was_named() {
    let tmp = TempDir::new("batch-relative");
    let set = tmp.path().join("set");
    simulate(&set, 2, 8, 33, 0.01, false);
    let in_dir = |dir: &Path, args: &[&str]| {
        let out = bin().args(args).current_dir(dir).output().unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(out.status.success(), "{args:?}: {text}");
    };
    let parts = tmp.path().join("parts");
    std::fs::create_dir_all(&parts).unwrap();
    // Shard 1 with the set named relative to the temporary folder, shard 2
    // absolute.
    in_dir(
        tmp.path(),
        &[
            "eval",
            "--set",
            "set",
            "--reference",
            "ground-truth",
            "--shard",
            "1/2",
            "--out",
            "parts/p1.json",
        ],
    );
    in_dir(
        tmp.path(),
        &[
            "eval",
            "--set",
            s(&set),
            "--reference",
            "ground-truth",
            "--shard",
            "2/2",
            "--out",
            "parts/p2.json",
        ],
    );
    // Merged from elsewhere (the figures read the set's images).
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let report = tmp.path().join("merged/REPORT.json");
    in_dir(
        &elsewhere,
        &[
            "eval",
            "--merge",
            s(&parts.join("p1.json")),
            s(&parts.join("p2.json")),
            "--out",
            s(&report),
        ],
    );
    let r: svbrdf_inspector::eval::Report =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r.materials.len(), 2);
}
