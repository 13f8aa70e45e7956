//! Two reproductions side by side (`sanding reproduce --out A --compare B`): each of the
//! paper's claims judged on both, as two rocks (Table 2 as read and the calibrated
//! Castlegate, say) on the same cases and seeds, and for each claim that does not agree
//! on both, what the two verdicts point to.
//!
//! **The rule** (stated in `comparison.md`): each side's verdict is its ensemble verdict
//! ([`super::ensemble`]; a folder without seed folders counts as an ensemble of one). Where
//! either side is undecided, the seed decides the claim ("the seed"); where one side agrees
//! and the other disagrees, the rock does ("the rock"; "the set-up", size or seeds, where
//! both sides ran the same material); where both disagree, neither the rock
//! nor the seed explains it ("neither": the model or the reading of the paper). Where both
//! agree there is nothing to explain, and a claim not judged on one side is not compared.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::ensemble::{seed_trees, tallies, turns_on_one_seed, ClaimTally, EnsembleVerdict};
use crate::scenario::run::RunError;

/// What a claim's two verdicts point to, by the module's rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// Both agree.
    Nothing,
    /// One agrees, the other disagrees: the rock where the two ran different materials,
    /// else whatever else differs between them (size, seeds).
    Rock,
    /// Either is undecided.
    Seed,
    /// Both disagree.
    Neither,
    /// Not judged on one side.
    NotCompared,
}

impl Cause {
    /// The label in the table; `one_material` when both sides ran the same material.
    pub fn label(self, one_material: bool) -> &'static str {
        match self {
            Self::Nothing => "—",
            Self::Rock if one_material => "the set-up",
            Self::Rock => "the rock",
            Self::Seed => "the seed",
            Self::Neither => "neither",
            Self::NotCompared => "not compared",
        }
    }
}

/// The rule of the module's documentation.
pub fn cause(a: EnsembleVerdict, b: EnsembleVerdict) -> Cause {
    use EnsembleVerdict::*;
    match (a, b) {
        (NotJudged, _) | (_, NotJudged) => Cause::NotCompared,
        (Undecided, _) | (_, Undecided) => Cause::Seed,
        (Agrees, Agrees) => Cause::Nothing,
        (Disagrees, Disagrees) => Cause::Neither,
        _ => Cause::Rock,
    }
}

/// One side of a comparison: its folder, its seed trees and its claims' tallies.
struct Side {
    label: String,
    trees: Vec<(u64, PathBuf)>,
    tallies: Vec<ClaimTally>,
}

impl Side {
    fn of(out: &Path) -> Self {
        let mut trees = seed_trees(out);
        if trees.is_empty() {
            trees.push((0, out.to_path_buf()));
        }
        let tallies = tallies(&trees);
        Self {
            label: material_label(&trees),
            trees,
            tallies,
        }
    }

    fn seeds(&self) -> String {
        match self.trees.as_slice() {
            [(0, _)] => "one seed".into(),
            t => format!("{} seeds", t.len()),
        }
    }
}

/// The material the cases of these trees ran with: the named one `--material` gave, or
/// the presets' own (Table 2 as read).
fn material_label(trees: &[(u64, PathBuf)]) -> String {
    trees
        .iter()
        .find_map(|(_, d)| super::named_material(d))
        .unwrap_or_else(|| "table2".into())
}

fn cell(t: &ClaimTally) -> String {
    let (k, n) = t.counts();
    let one = if turns_on_one_seed(k, n) { "¹" } else { "" };
    format!("{k} of {n}: {}{one}", t.verdict().label())
}

/// The comparison table of the claims on `a` and `b`, the claims linked to the case
/// sections of `a_report`, and a line of how many claims each cause explains.
pub fn comparison_table(a: &Path, b: &Path, a_report: &str) -> Result<String, RunError> {
    let (sa, sb) = (Side::of(a), Side::of(b));
    let empty = |s: &Side| {
        s.tallies
            .iter()
            .all(|t| t.verdict() == EnsembleVerdict::NotJudged)
    };
    for (s, dir) in [(&sa, a), (&sb, b)] {
        if empty(s) {
            return Err(RunError::Refused(format!(
                "nothing to compare: {} holds no finished case of the reproduction",
                dir.display()
            )));
        }
    }
    let count = |c: Cause| {
        sa.tallies
            .iter()
            .zip(&sb.tallies)
            .filter(|(x, y)| cause(x.verdict(), y.verdict()) == c)
            .count()
    };
    let one = sa.label == sb.label;
    let mut r = format!(
        "**`{}` ({}) against `{}` ({}): both agree on {}; of the rest, {} explains {}, \
         the seed {}, neither {}; {} not compared.**\n\n",
        sa.label,
        sa.seeds(),
        sb.label,
        sb.seeds(),
        count(Cause::Nothing),
        Cause::Rock.label(one),
        count(Cause::Rock),
        count(Cause::Seed),
        count(Cause::Neither),
        count(Cause::NotCompared),
    );
    let _ = writeln!(
        r,
        "| case | the paper's claim | `{}`: holds in | `{}`: holds in | what the numbers point to |\n|---|---|---|---|---|",
        sa.label, sb.label
    );
    for (x, y) in sa.tallies.iter().zip(&sb.tallies) {
        let _ = writeln!(
            r,
            "| [{}]({a_report}#{}) | {} | {} | {} | {} |",
            x.case,
            x.case,
            x.paper,
            cell(x),
            cell(y),
            cause(x.verdict(), y.verdict()).label(one)
        );
    }
    r.push_str("\n¹ turns on one seed: one seed's other outcome would change the verdict.\n");
    Ok(r)
}

/// Writes `a/comparison.md`: the rule and [`comparison_table`] of `a` against `b`, linked
/// to `a`'s report.
pub fn write_comparison(a: &Path, b: &Path) -> Result<PathBuf, RunError> {
    let table = comparison_table(a, b, "report.md")?;
    let other = pathdiff(b, a);
    let text = format!(
        "# Two reproductions compared\n\nThe paper's claims judged on this folder's reproduction \
         ([report.md](report.md)) and on `{other}`'s, as `sanding reproduce --out A --compare B` \
         writes it.\n\nThe rule: each side's verdict is its ensemble verdict (a claim agrees where \
         it holds in at least two thirds of the seeds that judged it, disagrees where it holds in \
         at most a third, and is undecided in between; a single run is an ensemble of one). Where \
         either side is undecided, the claim turns on **the seed**; where one side agrees and the \
         other disagrees, on **the rock** (on **the set-up**, size or seeds, where both ran one \
         material); where both disagree, on **neither** (the model, or the \
         reading of the paper).\n\n{table}"
    );
    let path = a.join("comparison.md");
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .map_err(|e| RunError::Refused(format!("{}: {e}", path.display())))?;
    Ok(path)
}

/// `to` as written relative to `from` where it lies beside or below it, else as given.
fn pathdiff(to: &Path, from: &Path) -> String {
    let parent = from.parent().unwrap_or(from);
    to.strip_prefix(parent)
        .map(|p| format!("../{}", p.display()))
        .unwrap_or_else(|_| to.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_of_causes() {
        use EnsembleVerdict::*;
        let cases = [
            ((Agrees, Agrees), Cause::Nothing),
            ((Agrees, Disagrees), Cause::Rock),
            ((Disagrees, Agrees), Cause::Rock),
            ((Disagrees, Disagrees), Cause::Neither),
            ((Undecided, Agrees), Cause::Seed),
            ((Disagrees, Undecided), Cause::Seed),
            ((Undecided, Undecided), Cause::Seed),
            ((NotJudged, Agrees), Cause::NotCompared),
            ((Undecided, NotJudged), Cause::NotCompared),
        ];
        for ((a, b), c) in cases {
            assert_eq!(cause(a, b), c, "{a:?}, {b:?}");
            assert_eq!(cause(b, a), c, "the rule is symmetric: {b:?}, {a:?}");
        }
    }

    #[test]
    fn an_empty_folder_is_refused() {
        let d = std::env::temp_dir().join(format!("sanding-cmp-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let e = comparison_table(&d, &d, "r.md").unwrap_err().to_string();
        assert!(e.contains("nothing to compare"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
