//! "Did you mean": the nearest of the valid names to a misspelt one, for
//! the loader's messages. Edit distance (insertions, deletions,
//! substitutions and swaps of neighbours, each one edit), allowed to grow
//! with the name: one edit up to 4 characters, two up to 8, three beyond.
//! A name that differs only in case is always suggested.

/// `: did you mean `bottle`?` for `botle` among `candidates`, or nothing.
pub(crate) fn did_you_mean<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> String {
    nearest(name, candidates)
        .map(|c| format!(": did you mean `{c}`?"))
        .unwrap_or_default()
}

fn nearest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let len = name.chars().count();
    let allowed = match len {
        0..=4 => 1,
        5..=8 => 2,
        _ => 3,
    };
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        if c == name {
            continue;
        }
        let d = if c.eq_ignore_ascii_case(name) {
            0
        } else {
            distance(name, c)
        };
        if d <= allowed && best.is_none_or(|(b, _)| d < b) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// Optimal string alignment distance over characters.
fn distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut rows = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in rows.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in rows[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut d = (rows[i - 1][j] + 1)
                .min(rows[i][j - 1] + 1)
                .min(rows[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                d = d.min(rows[i - 2][j - 2] + 1);
            }
            rows[i][j] = d;
        }
    }
    rows[a.len()][b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_misses_are_suggested_and_far_ones_are_not() {
        let objects = ["rover", "bottle", "counter", "bar"];
        assert_eq!(did_you_mean("botle", objects), ": did you mean `bottle`?");
        assert_eq!(did_you_mean("cuonter", objects), ": did you mean `counter`?");
        assert_eq!(did_you_mean("Bottle", objects), ": did you mean `bottle`?");
        assert_eq!(
            did_you_mean("handempy", ["at", "handempty", "holding"]),
            ": did you mean `handempty`?"
        );
        assert_eq!(did_you_mean("table", objects), "");
        assert_eq!(did_you_mean("x", ["y"]), ": did you mean `y`?");
        assert_eq!(did_you_mean("ab", ["cd"]), "");
    }
}
