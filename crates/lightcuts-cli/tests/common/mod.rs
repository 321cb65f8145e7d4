//! What the binary's integration tests share: a temporary directory that
//! holds one test's files and runs `lightcuts` inside it.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// A temporary directory holding the files of one test.
pub struct Dir {
    pub tmp: tempfile::TempDir,
}

impl Dir {
    pub fn new() -> Self {
        Dir {
            tmp: tempfile::tempdir().unwrap(),
        }
    }
    pub fn path(&self, name: &str) -> PathBuf {
        self.tmp.path().join(name)
    }
    pub fn write(&self, name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, contents).unwrap();
        p
    }
    /// Names of the files in the directory, sorted.
    pub fn files(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
    /// Run `lightcuts` in this directory.
    pub fn run(&self, args: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_lightcuts"))
            .args(args)
            .current_dir(self.tmp.path())
            .output()
            .unwrap()
    }

    /// Check a failed run of `lightcuts args` here: exit status 2 within 30 s,
    /// one line `lightcuts: error: ...` on stderr (warning lines aside) that
    /// contains every one of `needles` (any of the `|`-separated alternatives
    /// of a needle), no panic, and no new file. Returns the message.
    pub fn assert_fails(&self, args: &[&str], needles: &[&str]) -> String {
        let before = self.files();
        let t = Instant::now();
        let out = self.run(args);
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(
            out.status.code(),
            Some(2),
            "lightcuts {args:?}: status {:?}, stderr: {stderr}",
            out.status
        );
        let msg: Vec<&str> = stderr
            .lines()
            .filter(|l| !l.starts_with("lightcuts: warning"))
            .collect();
        assert_eq!(msg.len(), 1, "lightcuts {args:?}: not one line: {stderr}");
        let msg = msg[0].to_string();
        assert!(msg.starts_with("lightcuts: error: "), "{msg}");
        assert!(!msg.contains("panicked") && !msg.contains("internal error"), "{msg}");
        for n in needles {
            assert!(
                n.split('|').any(|alt| msg.contains(alt)),
                "lightcuts {args:?}: message `{msg}` does not name `{n}`"
            );
        }
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "lightcuts {args:?} took {:?}",
            t.elapsed()
        );
        assert_eq!(self.files(), before, "lightcuts {args:?} left files behind");
        msg
    }
}
