//! The command-line reference as Markdown, from the same clap definitions
//! the binary parses with: `hbt reference > docs/cli.md`. A test
//! (`cli/tests/cli.rs`) fails when the checked-in page and the binary
//! differ, so the page cannot fall behind a flag.
//!
//! Written here rather than with clap-markdown: a hundred-odd lines, and the
//! page keeps our layout (one section per command, a table of its flags).

use clap::{Arg, ArgAction, Command};
use std::fmt::Write;

/// The whole reference: every command that is not hidden, in order.
pub fn markdown(mut root: Command) -> String {
    root.build();
    let mut out = String::new();
    out.push_str("# Command-line reference\n\n");
    out.push_str(
        "Generated from the binary's own definitions (`hbt reference > docs/cli.md`; \
         a test checks that this page matches the binary). \
         Back to the [README](../README.md).\n\n",
    );
    out.push_str("The options of `hbt` itself (marked global) may be given with any command.\n\n");
    let mut commands = Vec::new();
    collect(&root, &mut Vec::new(), &mut commands);
    for (path, _) in &commands {
        let anchor = path.join("-");
        let _ = writeln!(out, "- [`{}`](#{anchor})", path.join(" "));
    }
    out.push('\n');
    for (path, cmd) in &commands {
        section(&mut out, path, cmd);
    }
    out
}

fn collect<'a>(cmd: &'a Command, path: &mut Vec<String>, out: &mut Vec<(Vec<String>, &'a Command)>) {
    path.push(cmd.get_name().to_string());
    out.push((path.clone(), cmd));
    for sub in cmd
        .get_subcommands()
        .filter(|s| !s.is_hide_set() && s.get_name() != "help")
    {
        collect(sub, path, out);
    }
    path.pop();
}

fn section(out: &mut String, path: &[String], cmd: &Command) {
    let _ = writeln!(out, "## {}\n", path.join(" "));
    if let Some(about) = cmd.get_long_about().or(cmd.get_about()) {
        let _ = writeln!(out, "{}\n", about.to_string().trim());
    }
    let usage = cmd.clone().render_usage().to_string();
    let usage = usage.trim().trim_start_matches("Usage: ");
    let _ = writeln!(out, "```\n{usage}\n```\n");
    // The global options once, in the root's section.
    let root = path.len() == 1;
    let args: Vec<&Arg> = cmd
        .get_arguments()
        .filter(|a| !a.is_hide_set() && !matches!(a.get_id().as_str(), "help" | "version"))
        .filter(|a| root || !a.is_global_set())
        .collect();
    if args.is_empty() {
        return;
    }
    out.push_str("| argument | what it is |\n|---|---|\n");
    for a in args {
        let _ = writeln!(out, "| {} | {} |", name(a), what(a));
    }
    out.push('\n');
}

/// `--seed <SEED>`, `-q, --quiet`, `<FILE>...`.
fn name(a: &Arg) -> String {
    let values = a
        .get_value_names()
        .map(|v| v.iter().map(|n| format!("<{n}>")).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| format!("<{}>", a.get_id().as_str().to_uppercase()));
    let takes = a.get_action().takes_values();
    let many =
        matches!(a.get_action(), ArgAction::Append) || a.get_num_args().is_some_and(|n| n.max_values() > 1);
    let dots = if many { "..." } else { "" };
    let text = if a.is_positional() {
        format!("{values}{dots}")
    } else {
        let mut flags = Vec::new();
        if let Some(s) = a.get_short() {
            flags.push(format!("-{s}"));
        }
        if let Some(l) = a.get_long() {
            flags.push(format!("--{l}"));
        }
        let flags = flags.join(", ");
        if takes {
            format!("{flags} {values}{dots}")
        } else {
            flags
        }
    };
    format!("`{}`", text.replace('|', "\\|"))
}

/// The help text on one line, then its default, choices, variable, scope.
fn what(a: &Arg) -> String {
    let mut text = a
        .get_long_help()
        .or(a.get_help())
        .map(|h| h.to_string().split_whitespace().collect::<Vec<_>>().join(" "))
        .unwrap_or_default();
    let mut notes = Vec::new();
    let defaults: Vec<String> = a
        .get_default_values()
        .iter()
        .map(|v| v.to_string_lossy().into_owned())
        .collect();
    if !defaults.is_empty() && a.get_action().takes_values() {
        notes.push(format!("default `{}`", defaults.join(",")));
    }
    let choices: Vec<String> = a
        .get_possible_values()
        .iter()
        .filter(|p| !p.is_hide_set())
        .map(|p| format!("`{}`", p.get_name()))
        .collect();
    if !choices.is_empty() && a.get_action().takes_values() {
        notes.push(format!("one of {}", choices.join(", ")));
    }
    if let Some(env) = a.get_env() {
        notes.push(format!("env `{}`", env.to_string_lossy()));
    }
    if a.is_global_set() {
        notes.push("global".to_string());
    }
    if a.is_required_set() {
        notes.push("required".to_string());
    }
    if !notes.is_empty() {
        if !text.is_empty() {
            text.push(' ');
        }
        let _ = write!(text, "({})", notes.join("; "));
    }
    text.replace('|', "\\|")
}
