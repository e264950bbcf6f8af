//! The `navfi` binary as a user runs it: output, JSON shape, exit codes.

use serde_json::Value;
use std::process::{Command, Output};

fn navfi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_navfi"))
        .args(args)
        .output()
        .expect("run navfi")
}

fn json(args: &[&str]) -> Value {
    let out = navfi(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

#[test]
fn formats_json_lists_every_builtin_with_range_and_resolution() {
    let list = json(&["formats", "--json"]);
    let list = list.as_array().unwrap();
    let names: Vec<&str> = list.iter().map(|f| f["format"].as_str().unwrap()).collect();
    for name in [
        "Q(1,0,7)",
        "Q(1,4,11)",
        "Q(1,7,8)",
        "Q(1,10,5)",
        "fp32",
        "fp16",
        "bf16",
    ] {
        assert!(names.contains(&name), "{name} missing from {names:?}");
    }
    let q = list.iter().find(|f| f["format"] == "Q(1,7,8)").unwrap();
    assert_eq!(q["bits"], 16);
    assert_eq!(q["min"], -128.0);
    assert_eq!(q["max"], 128.0 - 1.0 / 256.0);
    assert_eq!(q["resolution"], 1.0 / 256.0);
}

#[test]
fn bits_json_gives_word_fields_and_decoded_value() {
    let rows = json(&["bits", "q1.4.11", "0.7", "-3.25", "100", "--json"]);
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0]["format"], "Q(1,4,11)");
    assert_eq!(rows[0]["value"], 0.7);
    assert_eq!(rows[0]["word"], "0x059A"); // round(0.7 * 2048) = 1434
    assert_eq!(rows[0]["decoded"], 1434.0 / 2048.0);
    assert_eq!(rows[1]["word"], "0xE600");
    assert_eq!(rows[1]["fields"]["sign"], "1");
    assert_eq!(rows[1]["fields"]["integer"], "1100");
    assert_eq!(rows[1]["binary"], "1_1100_11000000000");
    assert_eq!(rows[2]["saturated"], true);
    assert_eq!(rows[2]["word"], "0x7FFF");
}

#[test]
fn bits_keeps_float_specials_and_decodes_words() {
    let rows = json(&["bits", "fp16", "--json", "--", "nan", "-inf"]);
    assert_eq!(rows[0]["decoded"], "nan");
    assert_eq!(rows[1]["word"], "0xFC00");
    assert_eq!(rows[1]["decoded"], "-inf");
    let rows = json(&[
        "bits",
        "Q(1,0,7)",
        "--words",
        "0x80",
        "0b01000000",
        "--json",
    ]);
    assert_eq!(rows[0]["decoded"], -1.0);
    assert_eq!(rows[1]["decoded"], 0.5);
}

#[test]
fn text_output_is_one_line_per_value() {
    let out = navfi(&["bits", "bf16", "1", "-2.5"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 2);
    assert!(text.contains("0x3F80"), "{text}");
    assert!(text.contains("0xC020"), "{text}");
}

#[test]
fn usage_and_input_errors_exit_2_naming_the_argument() {
    for (args, needle) in [
        (&["bits", "q9.9", "1"][..], "q9.9"),
        (&["bits", "fp8", "1"][..], "fp8"),
        (&["bits", "q1.0.7", "abc"][..], "abc"),
        (&["bits", "q1.0.7", "--words", "0x100"][..], "0x100"),
        (&["bits", "q1.0.7"][..], "VALUES"),
        (&["formats", "--colour"][..], "--colour"),
        (&["frobnicate"][..], "frobnicate"),
    ] {
        let out = navfi(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?} wrote to stdout");
    }
}
