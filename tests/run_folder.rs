//! The typed run folder against the committed reproduction folders: every `summary.json`
//! reads as a `RunSummary` with every key a field, and writes back the same figures.

use std::path::{Path, PathBuf};

use sanding::run_folder::RunSummary;
use serde_json::Value;

fn summaries(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            summaries(&p, out);
        } else if p.file_name().is_some_and(|n| n == "summary.json") {
            out.push(p);
        }
    }
}

/// Every key of `file` is in `back` with the same value (objects compared key by key);
/// keys only `back` has are `null` (figures older folders lack).
fn same_keys(path: &str, file: &Value, back: &Value) {
    let (Value::Object(f), Value::Object(b)) = (file, back) else {
        assert_eq!(file, back, "{path}");
        return;
    };
    for (k, v) in f {
        let w = b
            .get(k)
            .unwrap_or_else(|| panic!("{path}.{k}: not a field of RunSummary"));
        same_keys(&format!("{path}.{k}"), v, w);
    }
    for (k, w) in b {
        assert!(
            f.contains_key(k) || w.is_null(),
            "{path}.{k}: written but not in the file"
        );
    }
}

#[test]
fn every_committed_summary_round_trips() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/reproduction");
    let mut files = Vec::new();
    summaries(&root, &mut files);
    assert!(files.iter().any(|p| p.starts_with(root.join("quick"))));
    assert!(files.len() >= 40, "{} summaries", files.len());
    for p in files {
        let name = p.display().to_string();
        let text = std::fs::read_to_string(&p).unwrap();
        let file: Value = serde_json::from_str(&text).unwrap();
        let s: RunSummary = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let back: Value = serde_json::from_str(&s.to_json()).unwrap();
        same_keys(&name, &file, &back);
        let again: RunSummary = serde_json::from_str(&s.to_json()).unwrap();
        assert_eq!(again, s, "{name}");
    }
}
