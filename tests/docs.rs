//! The repository's text stands alone: it cites only what the repository holds, its links
//! resolve, the README stays short, and its results table is the generator's output.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file under `dir` (recursively) whose name ends with one of `exts`.
fn files(dir: &Path, exts: &[&str], out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            files(&p, exts, out);
        } else if exts
            .iter()
            .any(|e| p.to_string_lossy().ends_with(&format!(".{e}")))
        {
            out.push(p);
        }
    }
}

/// The project's own text: sources, tests, presets, the README, the docs, the Python
/// package and the examples.
fn texts() -> Vec<(PathBuf, String)> {
    let mut ps = vec![root().join("README.md")];
    for d in ["src", "tests", "docs", "python", "examples"] {
        files(&root().join(d), &["rs", "md", "toml", "py"], &mut ps);
    }
    ps.into_iter()
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap();
            (p, t)
        })
        .collect()
}

/// Nothing cites files outside the repository or speaks of the work's history. The
/// patterns are built from pieces so that this file does not match itself.
#[test]
fn no_citations_outside_the_repository() {
    let s = "\u{a7}";
    let fixed = [
        format!("spec {s}"),
        format!("DES{}", "IGN"),
        format!("../{}", "shared"),
        format!("{}/spec", "shared"),
        format!("{}/paper", "shared"),
        format!("{}/bench", "shared"),
        format!("the {}", "issue"),
    ];
    let mut bad = Vec::new();
    for (p, text) in texts() {
        for (n, line) in text.lines().enumerate() {
            let hit = fixed.iter().any(|f| line.contains(f.as_str()))
                || [
                    ("I", "ssue "),
                    ("i", "ssue "),
                    ("S", "ession "),
                    ("s", "ession "),
                ]
                .map(|(a, b)| format!("{a}{b}"))
                .iter()
                .any(|w| {
                    line.match_indices(w).any(|(i, _)| {
                        line[i + w.len()..]
                            .chars()
                            .next()
                            .is_some_and(|c| c.is_ascii_digit())
                    })
                });
            if hit {
                bad.push(format!("{}:{}: {line}", p.display(), n + 1));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "citations outside the repository:\n{}",
        bad.join("\n")
    );
}

/// The section numbers of `docs/physics.md`'s headings ("## 6. Flow" gives "6",
/// "### 6.4 Pressure" gives "6.4").
fn physics_sections() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("docs/physics.md")).unwrap();
    text.lines()
        .filter(|l| l.starts_with('#'))
        .filter_map(|l| {
            let num = l.trim_start_matches('#').split_whitespace().next()?;
            let num = num.trim_end_matches('.');
            (!num.is_empty() && num.chars().all(|c| c.is_ascii_digit() || c == '.'))
                .then(|| num.to_string())
        })
        .collect()
}

/// The section numbers a citation of `docs/physics.md` names: every `§N`, and the end of
/// a range `§N–M`, up to the end of the clause.
fn cited_sections(text: &str) -> Vec<String> {
    let number = |s: &str| -> String {
        let n: String = s
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.')
            .collect();
        n.trim_end_matches('.').to_string()
    };
    let mut out = Vec::new();
    for (i, _) in text.match_indices("docs/physics.md") {
        let rest = &text[i + "docs/physics.md".len()..];
        let clause = rest.split([')', ';', '\n', ':']).next().unwrap_or_default();
        for (j, c) in clause.char_indices() {
            let after = &clause[j + c.len_utf8()..];
            let range_end = c == '\u{2013}' && clause[..j].ends_with(|p: char| p.is_ascii_digit());
            if c == '\u{a7}' || range_end {
                let n = number(after);
                if !n.is_empty() {
                    out.push(n);
                }
            }
        }
    }
    out
}

/// Every `docs/physics.md §N` cited anywhere in the project's text is a section there.
#[test]
fn cited_physics_sections_exist() {
    let sections = physics_sections();
    assert!(
        sections.len() > 30,
        "docs/physics.md has too few numbered sections"
    );
    let mut missing = Vec::new();
    let mut cited = 0;
    for (p, text) in texts() {
        for n in cited_sections(&text) {
            cited += 1;
            if !sections.contains(&n) {
                missing.push(format!("{}: \u{a7}{n}", p.display()));
            }
        }
    }
    assert!(
        cited > 100,
        "only {cited} citations found: the parser is broken"
    );
    assert!(
        missing.is_empty(),
        "cited sections missing from docs/physics.md:\n{}",
        missing.join("\n")
    );
}

#[test]
fn citation_parser_reads_lists_and_ranges() {
    let t = "(docs/physics.md §6, §8.2, §10.4–10.5; not §9) and docs/physics.md §7.1's f";
    assert_eq!(cited_sections(t), ["6", "8.2", "10.4", "10.5", "7.1"]);
}

#[test]
fn readme_is_short() {
    let n = std::fs::read_to_string(root().join("README.md"))
        .unwrap()
        .lines()
        .count();
    assert!(n <= 220, "README.md has {n} lines (at most 220)");
}

/// The relative link targets of a Markdown text: `](target)` without the fragment.
fn links(text: &str) -> Vec<String> {
    text.match_indices("](")
        .filter_map(|(i, _)| {
            let rest = &text[i + 2..];
            let end = rest.find(')')?;
            let target = rest[..end].split_whitespace().next().unwrap_or_default();
            let target = target.split('#').next().unwrap_or_default();
            (!target.is_empty() && !target.contains("://") && !target.starts_with("mailto:"))
                .then(|| target.to_string())
        })
        .collect()
}

/// Every relative link in the README and in `docs/` (reports included) resolves.
#[test]
fn relative_links_resolve() {
    let mut mds = vec![root().join("README.md")];
    files(&root().join("docs"), &["md"], &mut mds);
    let mut broken = Vec::new();
    let mut n = 0;
    for md in &mds {
        let text = std::fs::read_to_string(md).unwrap();
        for l in links(&text) {
            n += 1;
            if !md.parent().unwrap().join(&l).exists() {
                broken.push(format!("{}: {l}", md.display()));
            }
        }
    }
    assert!(n > 50, "only {n} links found: the parser is broken");
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The README's text between `<!-- NAME:begin -->` and `<!-- NAME:end -->`.
fn readme_block(name: &str) -> String {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let (begin, end) = (
        format!("<!-- {name}:begin -->\n"),
        format!("<!-- {name}:end -->"),
    );
    let a = readme
        .find(&begin)
        .unwrap_or_else(|| panic!("README has no {name}:begin marker"))
        + begin.len();
    let b = readme
        .find(&end)
        .unwrap_or_else(|| panic!("README has no {name}:end marker"));
    readme[a..b].to_string()
}

/// The README's results table is what `sanding reproduce --results-table --out
/// docs/reproduction` prints from the committed reproduction.
#[test]
fn readme_results_table_is_generated() {
    let got = readme_block("results-table");
    let want = sanding::reproduce::agreement::results_table(
        &root().join("docs/reproduction"),
        "docs/reproduction/report.md",
    );
    assert!(
        want.contains("| agrees |"),
        "the generator found no finished case"
    );
    assert_eq!(
        got, want,
        "regenerate it: sanding reproduce --results-table --out docs/reproduction"
    );
}

/// The README's two-rock table, and the committed comparison.md, are what
/// `sanding reproduce --out docs/reproduction/quick-seeds --compare
/// docs/reproduction/quick-seeds-castlegate` writes from the committed ensembles.
#[test]
fn readme_rocks_table_is_generated() {
    let (a, b) = (
        root().join("docs/reproduction/quick-seeds"),
        root().join("docs/reproduction/quick-seeds-castlegate"),
    );
    let want = sanding::reproduce::compare::comparison_table(
        &a,
        &b,
        "docs/reproduction/quick-seeds/report.md",
    )
    .unwrap();
    assert!(
        want.contains("`table2` (5 seeds) against `castlegate` (5 seeds)"),
        "{want}"
    );
    assert_eq!(
        readme_block("rocks-table"),
        want,
        "regenerate it: sanding reproduce --results-table --out docs/reproduction/quick-seeds \
         --compare docs/reproduction/quick-seeds-castlegate"
    );
    let committed = std::fs::read_to_string(a.join("comparison.md")).unwrap();
    let own = sanding::reproduce::compare::comparison_table(&a, &b, "report.md").unwrap();
    assert!(
        committed.ends_with(&own),
        "regenerate docs/reproduction/quick-seeds/comparison.md: sanding reproduce --out \
         docs/reproduction/quick-seeds --compare docs/reproduction/quick-seeds-castlegate"
    );
}

/// The calibrated Castlegate's figures where the README, its material file and docs/lab.md
/// quote them are the record's (`docs/lab/castlegate/calibration.json`: the seed means of
/// the kept material's evaluation), rounded as shown, against Table 1's c = 4.3 MPa and
/// φ = 46.5°.
#[test]
fn castlegate_figures_quoted_are_the_records() {
    let rec: sanding::lab::Calibration = serde_json::from_str(
        &std::fs::read_to_string(root().join("docs/lab/castlegate/calibration.json")).unwrap(),
    )
    .unwrap();
    let e = rec
        .evaluations
        .iter()
        .find(|e| e.material == rec.material)
        .expect("the kept material's evaluation");
    let [e50, nu, ucs, c, phi] = e.measured;
    let nus: Vec<f64> = e.unconfined_nu_per_seed.iter().flatten().copied().collect();
    let nu0 = nus.iter().sum::<f64>() / nus.len() as f64;
    let read = |p: &str| std::fs::read_to_string(root().join(p)).unwrap();
    let readme = read("README.md").replace('\n', " ");
    for want in [
        format!("UCS {ucs:.1} MPa, ν {nu:.2};"),
        format!(
            "c and φ {:.0} % and {:.1}° off",
            100.0 * (c / 4.3 - 1.0),
            46.5 - phi
        ),
    ] {
        assert!(readme.contains(&want), "README: no \"{want}\"");
    }
    let toml = read("src/scenario/materials/castlegate.toml").replace("\n# ", " ");
    let want = format!(
        "UCS {ucs:.1} MPa, ν {nu:.3} (unconfined {nu0:.2}), E50 {e50:.2} GPa, c {c:.2} MPa, φ {phi:.1}°"
    );
    assert!(toml.contains(&want), "castlegate.toml: no \"{want}\"");
    let want = format!("| mean | {ucs:.2} | {e50:.2} | {nu:.3} | {nu0:.3} | {c:.2} | {phi:.1} |");
    assert!(
        read("docs/lab.md").contains(&want),
        "docs/lab.md: no \"{want}\""
    );
}

/// The MPI figures in docs/mpi.md and docs/performance.md are what `docs/mpi_scaling.py`
/// prints from the committed measurements (skipped without python3, unless `CI` is set).
#[test]
fn mpi_cost_and_scaling_figures_are_the_scripts_output() {
    let run = |args: &[&str]| {
        let out = std::process::Command::new("python3")
            .arg(root().join("docs/mpi_scaling.py"))
            .args(args)
            .current_dir(root())
            .output();
        match out {
            Ok(o) if o.status.success() => Some(String::from_utf8(o.stdout).unwrap()),
            Ok(o) => panic!(
                "mpi_scaling.py failed: {}",
                String::from_utf8_lossy(&o.stderr)
            ),
            Err(e) if std::env::var_os("CI").is_none() => {
                eprintln!("skipped: python3 not found ({e})");
                None
            }
            Err(e) => panic!("python3 not found ({e}), and CI is set"),
        }
    };
    let Some(scaling) = run(&[]) else { return };
    let perf = std::fs::read_to_string(root().join("docs/performance.md")).unwrap();
    assert!(
        perf.contains(scaling.trim()),
        "regenerate the scaling block of docs/performance.md: python3 docs/mpi_scaling.py"
    );
    let rounds = run(&["--rounds", "docs/mpi-rounds.jsonl"]).unwrap();
    let mpi = std::fs::read_to_string(root().join("docs/mpi.md")).unwrap();
    assert!(
        mpi.contains(rounds.trim()),
        "regenerate docs/mpi.md's cost table: python3 docs/mpi_scaling.py --rounds \
         docs/mpi-rounds.jsonl"
    );
}

/// The Table 2 study's tables in docs/lab.md, the figures its prose quotes and its
/// `summary.csv` are what `summarise.py` makes of the committed JSON files (skipped without
/// python3, unless `CI` is set).
#[test]
fn table2_study_figures_are_the_scripts_output() {
    let out = std::process::Command::new("python3")
        .arg(root().join("docs/lab/table2-study/summarise.py"))
        .arg("--check")
        .current_dir(root())
        .output();
    match out {
        Ok(o) => assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr)),
        Err(e) if std::env::var_os("CI").is_none() => eprintln!("skipped: python3 not found ({e})"),
        Err(e) => panic!("python3 not found ({e}), and CI is set"),
    }
}
