//! `lightcuts studio`: the first line on stdout names the server, which answers
//! the API; a scene that does not load is an error (exit 2) before any listening.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};

#[test]
fn studio_prints_its_address_and_serves() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lightcuts"))
        .args([
            "studio",
            "builtin:cornell-sockets",
            "--width",
            "16",
            "--height",
            "16",
            "--threads",
            "1",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .trim()
        .strip_prefix("studio: http://")
        .and_then(|a| a.strip_suffix('/'))
        .unwrap_or_else(|| panic!("first line: {line:?}"))
        .to_string();
    assert!(addr.starts_with("127.0.0.1:"), "loopback by default: {addr}");
    let mut s = std::net::TcpStream::connect(&addr).unwrap();
    s.write_all(b"GET /api/scene HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
        .unwrap();
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(resp.starts_with("HTTP/1.1 200"), "{resp}");
    assert!(resp.contains("\"sockets\"") && resp.contains("\"short\""), "{resp}");
}

#[test]
fn studio_of_a_missing_scene_fails_cleanly() {
    let out = Command::new(env!("CARGO_BIN_EXE_lightcuts"))
        .args(["studio", "no-such-scene.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such-scene.toml"), "{err}");
    assert!(out.stdout.is_empty());
}
