//! BEHAVIOR-1K's activity files (`problemN.bddl`, the `bddl` package): a
//! PDDL-like problem with `:objects`, `:init` and `:goal`. Read into a
//! [`Problem`]; every error names the file's line.
//!
//! The grammar taken: `(define (problem NAME) (:domain D) (:objects ...)
//! (:init ATOM...) (:goal FORMULA))`, where an atom is `(pred arg...)` or
//! `(not (pred arg...))` and a formula is an atom, `and`, `or`, `not`,
//! `imply`, `forall`, `exists`, `forn`, `forpairs` or `fornpairs` (BDDL's
//! quantifiers: `(forn (N) (?v - type) F)`, `(forpairs (?a - A) (?b - B) F)`,
//! `(fornpairs (N) (?a - A) (?b - B) F)`). Comments run from `;` to the end
//! of the line.

use std::fmt;

/// A parse error, with the 1-based line it is on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {message}")]
pub struct BddlError {
    pub line: usize,
    pub message: String,
}

fn err<T>(line: usize, message: impl Into<String>) -> Result<T, BddlError> {
    Err(BddlError {
        line,
        message: message.into(),
    })
}

/// An s-expression with the line it starts on.
#[derive(Debug, Clone, PartialEq)]
enum Sexp {
    Atom(String, usize),
    List(Vec<Sexp>, usize),
}

impl Sexp {
    fn line(&self) -> usize {
        match self {
            Sexp::Atom(_, l) | Sexp::List(_, l) => *l,
        }
    }
    fn atom(&self) -> Option<&str> {
        match self {
            Sexp::Atom(s, _) => Some(s),
            Sexp::List(..) => None,
        }
    }
    fn list(&self) -> Result<&[Sexp], BddlError> {
        match self {
            Sexp::List(v, _) => Ok(v),
            Sexp::Atom(s, l) => err(*l, format!("expected a list, found `{s}`")),
        }
    }
}

/// Nesting deeper than this is refused (a formula, not a stack overflow).
const MAX_DEPTH: usize = 64;

fn read(text: &str) -> Result<Vec<Sexp>, BddlError> {
    let mut stack: Vec<(Vec<Sexp>, usize)> = vec![(Vec::new(), 1)];
    let mut line = 1;
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\n' => line += 1,
            ';' => {
                for c in chars.by_ref() {
                    if c == '\n' {
                        line += 1;
                        break;
                    }
                }
            }
            '(' => {
                if stack.len() > MAX_DEPTH {
                    return err(line, format!("nested deeper than {MAX_DEPTH} levels"));
                }
                stack.push((Vec::new(), line));
            }
            ')' => {
                if stack.len() == 1 {
                    return err(line, "a `)` closes nothing");
                }
                let (items, start) = stack.pop().expect("an open list");
                stack
                    .last_mut()
                    .expect("the top")
                    .0
                    .push(Sexp::List(items, start));
            }
            // BEHAVIOR's own files hold a stray `\` after a list (once);
            // BDDL's reader passes over it, so this one does too.
            c if c.is_whitespace() || c == '\\' => {}
            _ => {
                let mut s = String::from(c);
                while let Some(&n) = chars.peek() {
                    if n.is_whitespace() || n == '(' || n == ')' || n == ';' {
                        break;
                    }
                    s.push(n);
                    chars.next();
                }
                stack.last_mut().expect("the top").0.push(Sexp::Atom(s, line));
            }
        }
    }
    if stack.len() > 1 {
        let (_, start) = stack.last().expect("an open list");
        return err(*start, "this `(` is never closed");
    }
    Ok(stack.pop().expect("the top").0)
}

/// `(pred arg...)`; arguments are object names or `?variables`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Atom {
    pub pred: String,
    pub args: Vec<String>,
    pub line: usize,
}

impl fmt::Display for Atom {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}", self.pred)?;
        for a in &self.args {
            write!(f, " {a}")?;
        }
        write!(f, ")")
    }
}

/// A quantified variable: `?name - type`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Var {
    pub name: String,
    pub ty: String,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Formula {
    Atom(Atom),
    Not(Box<Formula>),
    And(Vec<Formula>),
    Or(Vec<Formula>),
    Imply(Box<Formula>, Box<Formula>),
    Forall(Var, Box<Formula>),
    Exists(Var, Box<Formula>),
    /// At least `n` of the objects.
    ForN(usize, Var, Box<Formula>),
    /// Every `a` paired with its own `b` (a matching).
    ForPairs(Var, Var, Box<Formula>),
    /// `n` such pairs.
    ForNPairs(usize, Var, Var, Box<Formula>),
}

/// One activity's problem.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub name: String,
    /// Objects in declaration order, each with its type (a WordNet synset,
    /// `apple.n.01`).
    pub objects: Vec<(String, String)>,
    /// Init atoms and whether each is negated (`(not (open cabinet.n.01_1))`).
    pub init: Vec<(Atom, bool)>,
    pub goal: Formula,
}

fn atom_of(items: &[Sexp], line: usize) -> Result<Atom, BddlError> {
    let pred = items.first().and_then(Sexp::atom).ok_or_else(|| BddlError {
        line,
        message: "an atom needs a predicate name".into(),
    })?;
    let mut args = Vec::new();
    for a in &items[1..] {
        match a.atom() {
            Some(s) => args.push(s.to_string()),
            None => return err(a.line(), format!("`{pred}`: an argument is a list")),
        }
    }
    Ok(Atom {
        pred: pred.to_string(),
        args,
        line,
    })
}

/// `(?a - A ?b - B)` -> the variables.
fn vars(s: &Sexp) -> Result<Vec<Var>, BddlError> {
    let items = s.list()?;
    let mut out = Vec::new();
    let mut i = 0;
    while i < items.len() {
        let (Some(name), Some("-"), Some(ty)) = (
            items[i].atom(),
            items.get(i + 1).and_then(Sexp::atom),
            items.get(i + 2).and_then(Sexp::atom),
        ) else {
            return err(items[i].line(), "expected `?variable - type`");
        };
        if !name.starts_with('?') {
            return err(items[i].line(), format!("`{name}`: a variable starts with `?`"));
        }
        out.push(Var {
            name: name.to_string(),
            ty: ty.to_string(),
        });
        i += 3;
    }
    Ok(out)
}

fn one_var(s: &Sexp) -> Result<Var, BddlError> {
    let mut v = vars(s)?;
    if v.len() != 1 {
        return err(s.line(), format!("expected one variable, found {}", v.len()));
    }
    Ok(v.remove(0))
}

fn count(s: &Sexp) -> Result<usize, BddlError> {
    let items = s.list()?;
    match items {
        [Sexp::Atom(n, l)] => n.parse().or_else(|_| err(*l, format!("`{n}`: expected a count"))),
        _ => err(s.line(), "expected `(N)`"),
    }
}

fn formula(s: &Sexp) -> Result<Formula, BddlError> {
    let items = s.list()?;
    let line = s.line();
    let head = items.first().and_then(Sexp::atom).unwrap_or("");
    let rest = &items[items.len().min(1)..];
    let arity = |n: usize| -> Result<(), BddlError> {
        if rest.len() == n {
            Ok(())
        } else {
            err(line, format!("`{head}` takes {n} parts, found {}", rest.len()))
        }
    };
    let sub = |s: &Sexp| formula(s).map(Box::new);
    Ok(match head {
        "and" => Formula::And(rest.iter().map(formula).collect::<Result<_, _>>()?),
        "or" => Formula::Or(rest.iter().map(formula).collect::<Result<_, _>>()?),
        "not" => {
            arity(1)?;
            Formula::Not(sub(&rest[0])?)
        }
        "imply" => {
            arity(2)?;
            Formula::Imply(sub(&rest[0])?, sub(&rest[1])?)
        }
        "forall" | "exists" => {
            arity(2)?;
            let v = one_var(&rest[0])?;
            let f = sub(&rest[1])?;
            if head == "forall" {
                Formula::Forall(v, f)
            } else {
                Formula::Exists(v, f)
            }
        }
        "forn" => {
            arity(3)?;
            Formula::ForN(count(&rest[0])?, one_var(&rest[1])?, sub(&rest[2])?)
        }
        "forpairs" => {
            arity(3)?;
            Formula::ForPairs(one_var(&rest[0])?, one_var(&rest[1])?, sub(&rest[2])?)
        }
        "fornpairs" => {
            arity(4)?;
            Formula::ForNPairs(
                count(&rest[0])?,
                one_var(&rest[1])?,
                one_var(&rest[2])?,
                sub(&rest[3])?,
            )
        }
        "" => return err(line, "an empty formula"),
        _ => Formula::Atom(atom_of(items, line)?),
    })
}

/// Reads one activity file.
pub fn parse(text: &str) -> Result<Problem, BddlError> {
    let top = read(text)?;
    let [define] = top.as_slice() else {
        return err(
            top.get(1).map_or(1, Sexp::line),
            format!("expected one `(define ...)`, found {} top-level forms", top.len()),
        );
    };
    let items = define.list()?;
    if items.first().and_then(Sexp::atom) != Some("define") {
        return err(define.line(), "expected `(define (problem NAME) ...)`");
    }
    let mut name = None;
    let mut objects = None;
    let mut init = None;
    let mut goal = None;
    for part in &items[1..] {
        let p = part.list()?;
        match p.first().and_then(Sexp::atom) {
            Some("problem") => name = p.get(1).and_then(Sexp::atom).map(str::to_string),
            Some(":domain") => {}
            Some(":objects") => {
                let mut out = Vec::new();
                let mut pending: Vec<String> = Vec::new();
                let mut i = 1;
                while i < p.len() {
                    let Some(a) = p[i].atom() else {
                        return err(p[i].line(), "an object list holds names, `-` and types");
                    };
                    if a == "-" {
                        let Some(ty) = p.get(i + 1).and_then(Sexp::atom) else {
                            return err(p[i].line(), "`-` needs a type after it");
                        };
                        if pending.is_empty() {
                            return err(p[i].line(), format!("type `{ty}` names no objects"));
                        }
                        out.extend(pending.drain(..).map(|o| (o, ty.to_string())));
                        i += 2;
                    } else {
                        pending.push(a.to_string());
                        i += 1;
                    }
                }
                if let Some(o) = pending.first() {
                    return err(part.line(), format!("object `{o}` has no type"));
                }
                objects = Some(out);
            }
            Some(":init") => {
                let mut out = Vec::new();
                for a in &p[1..] {
                    let items = a.list()?;
                    if items.first().and_then(Sexp::atom) == Some("not") {
                        let [inner] = &items[1..] else {
                            return err(a.line(), "`not` takes one atom");
                        };
                        out.push((atom_of(inner.list()?, inner.line())?, false));
                    } else {
                        out.push((atom_of(items, a.line())?, true));
                    }
                }
                init = Some(out);
            }
            Some(":goal") => {
                // One formula; BEHAVIOR's own files sometimes list several,
                // which BDDL's parser takes as their conjunction.
                goal = Some(match &p[1..] {
                    [] => return err(part.line(), "`:goal` holds no formula"),
                    [f] => formula(f)?,
                    fs => Formula::And(fs.iter().map(formula).collect::<Result<_, _>>()?),
                });
            }
            Some(other) => return err(part.line(), format!("unknown section `{other}`")),
            None => return err(part.line(), "a section needs a name"),
        }
    }
    let line = define.line();
    Ok(Problem {
        name: name.ok_or_else(|| BddlError {
            line,
            message: "no `(problem NAME)`".into(),
        })?,
        objects: objects.ok_or_else(|| BddlError {
            line,
            message: "no `:objects`".into(),
        })?,
        init: init.ok_or_else(|| BddlError {
            line,
            message: "no `:init`".into(),
        })?,
        goal: goal.ok_or_else(|| BddlError {
            line,
            message: "no `:goal`".into(),
        })?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "(define (problem tidy-0)
  (:domain omnigibson)
  (:objects
     apple.n.01_1 apple.n.01_2 - apple.n.01 ; two apples
     table.n.02_1 - table.n.02
  )
  (:init (ontop apple.n.01_1 table.n.02_1) (not (open cabinet.n.01_1)) (inroom table.n.02_1 kitchen))
  (:goal (and (forall (?apple.n.01 - apple.n.01) (ontop ?apple.n.01 ?table.n.02_1))
              (forn (1) (?a - apple.n.01) (not (inside ?a ?table.n.02_1)))))
)";

    #[test]
    fn a_problem_reads_whole() {
        let p = parse(SMALL).unwrap();
        assert_eq!(p.name, "tidy-0");
        assert_eq!(p.objects.len(), 3);
        assert_eq!(p.objects[1], ("apple.n.01_2".into(), "apple.n.01".into()));
        assert_eq!(p.init.len(), 3);
        assert!(!p.init[1].1);
        let Formula::And(parts) = &p.goal else {
            panic!("{:?}", p.goal)
        };
        assert!(matches!(&parts[0], Formula::Forall(v, _) if v.ty == "apple.n.01"));
        assert!(matches!(&parts[1], Formula::ForN(1, _, _)));
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("(define (problem x)\n (:objects a - b)\n (:init (ontop a)\n").unwrap_err();
        assert_eq!(e.line, 3, "{e}");
        assert!(e.message.contains("never closed"), "{e}");
        let e = parse("(define (problem x)\n (:objects a b)\n (:init) (:goal (and)))").unwrap_err();
        assert_eq!((e.line, e.message.as_str()), (2, "object `a` has no type"));
        let e = parse("(define (problem x) (:objects a - b) (:init)\n (:goal (forall (a - b) (ontop a b))))")
            .unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        let deep = format!("{}{}", "(".repeat(100), ")".repeat(100));
        assert!(parse(&deep).unwrap_err().message.contains("deeper"));
    }
}
