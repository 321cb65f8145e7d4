//! Outputs under faults: an output directory that fills up, or that becomes
//! read-only while the render runs, makes the run fail with exit 2 and one
//! line, and leaves the previous file intact and no temporary file behind.
//! The directory is a small tmpfs mounted for the test; where that cannot be
//! done (not root, no `mount`), the test says so and skips.

mod common;

use common::Dir;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A tmpfs of `size` mounted on a fresh directory; unmounted on drop.
struct Tmpfs {
    _dir: Dir,
    mount: PathBuf,
}

impl Tmpfs {
    fn new(size: &str) -> Option<Tmpfs> {
        let dir = Dir::new();
        let mount = dir.path("mnt");
        std::fs::create_dir(&mount).ok()?;
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&mount)
            .output()
            .is_ok_and(|o| o.status.success());
        ok.then_some(Tmpfs { _dir: dir, mount })
    }
    fn remount_read_only(&self) -> bool {
        Command::new("mount")
            .args(["-o", "remount,ro"])
            .arg(&self.mount)
            .status()
            .is_ok_and(|s| s.success())
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.mount).status();
    }
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn one_error_line(out: &std::process::Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{:?}: {stderr}", out.status);
    assert_eq!(stderr.lines().count(), 1, "not one line: {stderr}");
    assert!(stderr.starts_with("lightcuts: error: "), "{stderr}");
    stderr
}

#[test]
fn a_full_output_directory_keeps_the_previous_image_and_no_temporary() {
    let Some(fs) = Tmpfs::new("96k") else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root and mount)");
        return;
    };
    let out = fs.mount.join("out.exr");
    let previous = b"the previous render".to_vec();
    std::fs::write(&out, &previous).unwrap();
    // A 256x256 float EXR (RGB + cut size) is far over the 96 KiB left.
    let dir = Dir::new();
    let run = dir.run(&[
        "render",
        "--width",
        "256",
        "--height",
        "256",
        "--spp",
        "1",
        "--indirect",
        "100",
        "--quiet",
        "-o",
        out.to_str().unwrap(),
    ]);
    let msg = one_error_line(&run);
    assert!(msg.contains("out.exr"), "{msg}");
    assert_eq!(std::fs::read(&out).unwrap(), previous, "the previous file changed");
    assert_eq!(names(&fs.mount), ["out.exr"], "a temporary file was left behind");
}

#[test]
fn an_output_directory_made_read_only_mid_run_keeps_the_previous_image() {
    let Some(fs) = Tmpfs::new("64m") else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root and mount)");
        return;
    };
    let out = fs.mount.join("out.png");
    let stats = fs.mount.join("stats.json");
    let previous = b"the previous render".to_vec();
    std::fs::write(&out, &previous).unwrap();
    // The run checks that it can write there first, then renders for several
    // seconds even on a quiet machine (96x72 finished inside the 800 ms once
    // the cut engine got faster); the directory turns read-only meanwhile.
    let child = Command::new(env!("CARGO_BIN_EXE_lightcuts"))
        .args([
            "render",
            "--width",
            "320",
            "--height",
            "240",
            "--indirect",
            "5000",
            "--threads",
            "1",
            "--quiet",
            "-o",
        ])
        .arg(&out)
        .arg("--stats")
        .arg(&stats)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(800));
    assert!(fs.remount_read_only(), "remount read-only failed");
    let run = child.wait_with_output().unwrap();
    let msg = one_error_line(&run);
    assert!(msg.contains("out.png") && msg.contains("Read-only"), "{msg}");
    assert_eq!(std::fs::read(&out).unwrap(), previous, "the previous file changed");
    assert_eq!(
        names(&fs.mount),
        ["out.png"],
        "a temporary or partial file was left behind"
    );
}
