//! The calibration reader against files written by `scipy.io.savemat` (see
//! `tests/fixtures/make_calibration_mat.py` for the formulas checked here), plain
//! and zlib-compressed, and our own writer read back by our reader.

use std::path::Path;
use svbrdf_inspector::io::calibration::Calibration;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn check(cal: &Calibration) {
    let leds: Vec<u16> = (1..=24).chain([26, 27, 28, 31, 32]).collect();
    assert_eq!(
        cal.rotations.iter().map(|r| r.degrees).collect::<Vec<_>>(),
        vec![0, 45, 90, 135, 180]
    );
    for rot in &cal.rotations {
        let r = f32::from(rot.degrees);
        assert_eq!(rot.leds_mm.keys().copied().collect::<Vec<_>>(), leds);
        for (&k, p) in &rot.leds_mm {
            let k = f32::from(k);
            assert_eq!((p.x, p.y, p.z), (k, -k, 500.0 + r));
        }
        assert_eq!(rot.cameras_mm.len(), 4);
        for (&c, p) in &rot.cameras_mm {
            assert_eq!((p.x, p.y, p.z), (10.0 * f32::from(c), 0.0, 600.0 + r));
        }
        assert_eq!(rot.lls_corners_mm.len(), 14);
        for (a, quad) in rot.lls_corners_mm.iter().enumerate() {
            for (j, c) in quad.iter().enumerate() {
                let v = |i: usize| (100 * i + 10 * j + a) as f32 + r;
                assert_eq!(
                    (c.x, c.y, c.z),
                    (v(0), v(1), v(2)),
                    "corner {j} of angle {a}"
                );
            }
        }
    }
    assert_eq!(
        cal.lls_angles_deg,
        (0..14).map(|k| -2.0 + 6.0 * k as f32).collect::<Vec<_>>()
    );
    assert_eq!(cal.poly2pan_indices, (289..389).collect::<Vec<usize>>());
    for (k, w) in cal.poly2pan_weights.iter().enumerate() {
        let k = k as f32;
        assert!(
            (w[0] - k / 1000.0).abs() < 1e-6
                && (w[1] - 2.0 * k / 1000.0).abs() < 1e-6
                && (w[2] - 3.0 * k / 1000.0).abs() < 1e-6
        );
    }
}

#[test]
fn reads_scipy_savemat_output() {
    check(&Calibration::read(&fixture("calibration_scipy.mat")).unwrap());
}

#[test]
fn reads_scipy_compressed_output() {
    check(&Calibration::read(&fixture("calibration_scipy_compressed.mat")).unwrap());
}

#[test]
fn our_writer_round_trips() {
    let cal = Calibration::read(&fixture("calibration_scipy.mat")).unwrap();
    let out = std::env::temp_dir().join(format!("svbrdf-cal-{}.mat", std::process::id()));
    cal.write(&out).unwrap();
    let back = Calibration::read(&out).unwrap();
    std::fs::remove_file(&out).unwrap();
    assert_eq!(back, cal);
}

#[test]
fn damaged_calibration_is_an_error_naming_the_file() {
    let bytes = std::fs::read(fixture("calibration_scipy.mat")).unwrap();
    let out = std::env::temp_dir().join(format!("svbrdf-cal-trunc-{}.mat", std::process::id()));
    std::fs::write(&out, &bytes[..bytes.len() / 2]).unwrap();
    let err = Calibration::read(&out).unwrap_err().to_string();
    std::fs::remove_file(&out).unwrap();
    assert!(err.contains("svbrdf-cal-trunc"), "{err}");
}
