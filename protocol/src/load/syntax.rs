//! The small text syntax inside the TOML strings:
//! literals `not on(?o, counter)`, predicate declarations `on(item, place)`,
//! parameters `?from - place`, objects `cup plate - item`.

/// A parsed `name(arg, ...)` with an optional leading `not`.
#[derive(Debug, PartialEq, Eq)]
pub(crate) struct LitSyntax<'a> {
    pub positive: bool,
    pub name: &'a str,
    pub args: Vec<&'a str>,
}

pub(crate) fn parse_literal(s: &str) -> Result<LitSyntax<'_>, String> {
    let t = s.trim();
    let (positive, rest) = match t.strip_prefix("not ") {
        Some(r) => (false, r.trim_start()),
        None => (true, t),
    };
    let open = rest
        .find('(')
        .ok_or_else(|| format!("`{s}` is not of the form `name(arg, ...)`"))?;
    if !rest.ends_with(')') {
        return Err(format!("`{s}` does not end with `)`"));
    }
    let name = rest[..open].trim();
    if !is_ident(name) {
        return Err(format!("`{name}` is not a valid name in `{s}`"));
    }
    let inner = rest[open + 1..rest.len() - 1].trim();
    let args: Vec<&str> = if inner.is_empty() {
        Vec::new()
    } else {
        inner.split(',').map(str::trim).collect()
    };
    for a in &args {
        let bare = a.strip_prefix('?').unwrap_or(a);
        if !is_ident(bare) && *a != "?" {
            return Err(format!("`{a}` is not a valid argument in `{s}`"));
        }
    }
    Ok(LitSyntax { positive, name, args })
}

/// `?from - place` -> (`from`, `place`).
pub(crate) fn parse_param(s: &str) -> Result<(&str, &str), String> {
    let (name, ty) = s
        .split_once(" - ")
        .ok_or_else(|| format!("`{s}` is not of the form `?name - type`"))?;
    let name = name
        .trim()
        .strip_prefix('?')
        .ok_or_else(|| format!("parameter `{}` must start with `?`", name.trim()))?;
    let ty = ty.trim();
    if !is_ident(name) || !is_ident(ty) {
        return Err(format!("`{s}` is not of the form `?name - type`"));
    }
    Ok((name, ty))
}

/// `cup plate - item container` -> ([cup, plate], [item, container]).
pub(crate) fn parse_objects(s: &str) -> Result<(Vec<&str>, Vec<&str>), String> {
    let (names, types) = s
        .split_once(" - ")
        .ok_or_else(|| format!("`{s}` is not of the form `name... - type...`"))?;
    let names: Vec<&str> = names.split_whitespace().collect();
    let types: Vec<&str> = types.split_whitespace().collect();
    if names.is_empty() || types.is_empty() {
        return Err(format!("`{s}` needs at least one name and one type"));
    }
    for n in names.iter().chain(&types) {
        if !is_ident(n) {
            return Err(format!("`{n}` is not a valid name in `{s}`"));
        }
    }
    Ok((names, types))
}

pub(crate) fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals() {
        let l = parse_literal("not on(?o, counter)").unwrap();
        assert!(!l.positive);
        assert_eq!(l.name, "on");
        assert_eq!(l.args, vec!["?o", "counter"]);
        assert_eq!(parse_literal("done()").unwrap().args.len(), 0);
        assert!(parse_literal("on(a, b").is_err());
        assert!(parse_literal("on a b").is_err());
        assert!(parse_literal("on(a b)").is_err());
    }

    #[test]
    fn params_and_objects() {
        assert_eq!(parse_param("?from - place").unwrap(), ("from", "place"));
        assert!(parse_param("from - place").is_err());
        let (n, t) = parse_objects("cup plate - item container").unwrap();
        assert_eq!(n, vec!["cup", "plate"]);
        assert_eq!(t, vec!["item", "container"]);
        assert!(parse_objects("cup").is_err());
    }
}
