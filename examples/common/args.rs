//! The command line of the render host and the accuracy harness: options written
//! `--flag VALUE` or `--flag=VALUE`, the parsers of their values, the `--help` text grouped by
//! topic, and errors of one line each, with the exit status that goes with them: 2 when the
//! command line cannot be run as written, 1 when an input (a file, a feature of this build)
//! cannot be used.

use std::fmt::Display;
use std::io::Write;
use std::process::ExitCode;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};

/// Why a program stops before it is done.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Error {
    /// The command line cannot be run as written: an unknown option, a missing or bad value,
    /// options that conflict. Exit status 2.
    Usage(String),
    /// An input cannot be used: a file that is missing, unreadable or corrupt, a format or
    /// estimator this build was compiled without, a scene that cannot be prepared. Exit
    /// status 1.
    Input(String),
}

impl Error {
    /// The exit status: 2 for the command line, 1 for an input.
    pub fn status(&self) -> u8 {
        match self {
            Error::Usage(_) => 2,
            Error::Input(_) => 1,
        }
    }

    /// What is wrong, as given.
    pub fn message(&self) -> &str {
        match self {
            Error::Usage(m) | Error::Input(m) => m,
        }
    }

    /// The line for stderr: `program: message`, folded onto one line.
    pub fn line(&self, program: &str) -> String {
        format!("{program}: {}", one_line(self.message()))
    }
}

/// A command-line error.
pub fn usage(message: impl Into<String>) -> Error {
    Error::Usage(message.into())
}

/// An input error.
pub fn input(message: impl Into<String>) -> Error {
    Error::Input(message.into())
}

/// A message on one line: each run of white space that holds a line break or a tab (a
/// Python traceback, say) becomes one space, and the `(os error N)` that Rust appends to
/// system errors goes (the words before it say the same).
pub fn one_line(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut run = String::new();
    for c in message.trim().chars() {
        if c.is_whitespace() {
            run.push(c);
            continue;
        }
        if !run.is_empty() {
            out.push_str(if run.chars().all(|c| c == ' ') {
                &run
            } else {
                " "
            });
            run.clear();
        }
        out.push(c);
    }
    while let Some(start) = out.find(" (os error ") {
        let Some(len) = out[start..].find(')') else {
            break;
        };
        out.replace_range(start..start + len + 1, "");
    }
    out
}

/// Make a panic (a bug, never an input's fault) print one line, once, in place of Rust's
/// report and its note on backtraces: `program: internal error: WHAT (at FILE:LINE)`.
pub fn one_line_panics(program: &'static str) {
    static REPORTED: AtomicBool = AtomicBool::new(false);
    std::panic::set_hook(Box::new(move |info| {
        if REPORTED.swap(true, Ordering::Relaxed) {
            return;
        }
        let payload = info.payload();
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".to_string());
        let at = info
            .location()
            .map(|l| format!(" (at {}:{})", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("{program}: internal error: {}{at}", one_line(&what));
    }));
}

/// `program (igloo X.Y.Z)`.
pub fn version(program: &str) -> String {
    format!("{program} (igloo {})", env!("CARGO_PKG_VERSION"))
}

/// One option: its name, the placeholder of its value (empty when it takes none), what it
/// does, and what it is when not given.
pub struct Flag {
    /// `--width`.
    pub name: &'static str,
    /// A one-letter alias (`-h`), if any.
    pub short: Option<&'static str>,
    /// `W`, `PATH`, `on|off`; empty for an option that takes no value.
    pub value: &'static str,
    /// What it does, in a phrase or two.
    pub help: &'static str,
    /// What it is when not given.
    pub default: Default,
}

/// What an option is when not given, as `--help` shows it.
pub enum Default {
    /// Nothing to show (`--help`).
    None,
    /// A value the option itself accepts (`720`, `off`): the tests check that giving it
    /// changes nothing.
    Value(&'static str),
    /// Words (`all cores`).
    Words(&'static str),
}

impl Flag {
    /// An option with no default shown.
    pub const fn new(name: &'static str, value: &'static str, help: &'static str) -> Flag {
        Flag {
            name,
            short: None,
            value,
            help,
            default: Default::None,
        }
    }

    /// With a one-letter alias.
    pub const fn short(self, short: &'static str) -> Flag {
        Flag {
            short: Some(short),
            ..self
        }
    }

    /// With a default that is a value the option accepts.
    pub const fn default(self, value: &'static str) -> Flag {
        Flag {
            default: Default::Value(value),
            ..self
        }
    }

    /// With a default said in words.
    pub const fn default_is(self, words: &'static str) -> Flag {
        Flag {
            default: Default::Words(words),
            ..self
        }
    }

    /// `-h, --help` or `--width W`.
    fn synopsis(&self) -> String {
        let mut s = String::new();
        if let Some(short) = self.short {
            s.push_str(short);
            s.push_str(", ");
        }
        s.push_str(self.name);
        if !self.value.is_empty() {
            s.push(' ');
            s.push_str(self.value);
        }
        s
    }
}

/// Options under one heading of `--help`.
pub struct Group {
    pub title: &'static str,
    pub flags: &'static [Flag],
}

/// `--help` and `--version`, the last group of every program.
pub const HELP: Flag = Flag::new("--help", "", "print this help and exit").short("-h");
pub const VERSION: Flag = Flag::new(
    "--version",
    "",
    "print the program's and igloo's version and exit",
)
.short("-V");

/// Width `--help` fits in.
pub const COLUMNS: usize = 100;

/// Stands for a space [`wrap`] does not break at (no white space itself).
const GLUE: char = '\u{1f}';

/// The options of `groups` as `--help` shows them: a heading per group, then each option with
/// its value, what it does and its default, the descriptions aligned in one column and wrapped
/// to [`COLUMNS`].
pub fn help_text(groups: &[Group]) -> String {
    let flags = groups.iter().flat_map(|g| g.flags.iter());
    let widest = flags.map(|f| f.synopsis().len()).max().unwrap_or(0);
    let column = 2 + widest + 2;
    let mut out = String::new();
    for (i, group) in groups.iter().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        out.push_str(group.title);
        out.push_str(":\n");
        for flag in group.flags {
            let mut text = flag.help.to_string();
            match flag.default {
                Default::None => {}
                // A default of one word stays on the line of its "(default:".
                Default::Value(d) | Default::Words(d) => {
                    text.push_str(&format!(" (default:{GLUE}{d})"));
                }
            }
            let lines = wrap(&text, COLUMNS - column);
            let synopsis = flag.synopsis();
            for (k, line) in lines.iter().enumerate() {
                let left = if k == 0 { synopsis.as_str() } else { "" };
                let line = line.replace(GLUE, " ");
                out.push_str(&format!("  {left:<w$}{line}\n", w = column - 2));
            }
        }
    }
    out
}

/// `text` cut at spaces into lines of at most `width` characters (a longer word stands alone).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() || lines.is_empty() {
        lines.push(line);
    }
    lines
}

/// What a command line asks for: the program's work with its settings, or its help or version.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Command<A> {
    /// The work, with its settings ([`split`]: the options in order, each as its name in the
    /// table and its value).
    Run(A),
    /// `-h` or `--help` anywhere.
    Help,
    /// `-V` or `--version` anywhere (and no `--help`).
    Version,
}

/// The options [`split`] found, in order, each as its name in the table and its value.
pub type Options = Vec<(&'static str, String)>;

/// Split the arguments after the program name into options and values, checked against the
/// options in `groups`: each option takes its value as the next argument or after `=`
/// (`--width 96`, `--width=96`); an argument that begins with `--` is never taken as a value,
/// so `--width --height 5` is a missing value (`--camera=--odd` passes one that begins so).
/// `--help` and `--version` win over everything else on the line.
pub fn split(
    program: &str,
    groups: &'static [Group],
    args: impl IntoIterator<Item = String>,
) -> Result<Command<Options>, Error> {
    let args: Vec<String> = args.into_iter().collect();
    let is = |flag: &Flag, a: &str| a == flag.name || flag.short == Some(a);
    if args.iter().any(|a| is(&HELP, a)) {
        return Ok(Command::Help);
    }
    if args.iter().any(|a| is(&VERSION, a)) {
        return Ok(Command::Version);
    }
    let table: Vec<&'static Flag> = groups.iter().flat_map(|g| g.flags.iter()).collect();
    let mut out = Vec::new();
    let mut it = args.into_iter();
    while let Some(arg) = it.next() {
        let (name, inline) = match arg.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n.to_string(), Some(v.to_string())),
            _ => (arg.clone(), None),
        };
        let Some(flag) = table.iter().find(|f| is(f, &name)) else {
            return Err(unknown(program, &table, &name));
        };
        if flag.value.is_empty() {
            return Err(usage(format!("{}: takes no value", flag.name)));
        }
        let value = match inline {
            Some(v) => v,
            None => match it.next() {
                Some(v) if !v.starts_with("--") => v,
                _ => {
                    return Err(usage(format!(
                        "{}: missing its value ({} {})",
                        flag.name, flag.name, flag.value
                    )))
                }
            },
        };
        out.push((flag.name, value));
    }
    Ok(Command::Run(out))
}

/// The error for an argument that is no option of the table, with the nearest name where one
/// is a slip of the keyboard away.
fn unknown(program: &str, table: &[&'static Flag], arg: &str) -> Error {
    if !arg.starts_with('-') {
        return usage(format!(
            "{arg:?}: unexpected argument ({program} takes only options; {program} --help lists them)"
        ));
    }
    let nearest = table
        .iter()
        .map(|f| (edit_distance(arg, f.name), f.name))
        .min()
        .filter(|&(d, _)| d <= 2);
    match nearest {
        Some((_, name)) => usage(format!("{arg}: unknown option; did you mean {name}?")),
        None => usage(format!(
            "{arg}: unknown option ({program} --help lists them)"
        )),
    }
}

/// Levenshtein distance, for the suggestion of an unknown option.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (diagonal + usize::from(ca != cb))
                .min(row[j] + 1)
                .min(row[j + 1] + 1);
            diagonal = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// A program's `main`: [`one_line_panics`], then `main_with` on the arguments after the
/// program's name, stdout and stderr; the status it returns is the exit status.
pub fn main(
    program: &'static str,
    main_with: fn(Vec<String>, &mut dyn Write, &mut dyn Write) -> u8,
) -> ExitCode {
    one_line_panics(program);
    let arguments = std::env::args().skip(1).collect();
    ExitCode::from(main_with(
        arguments,
        &mut std::io::stdout(),
        &mut std::io::stderr(),
    ))
}

/// What a program's `main` does with its command line, `command` as its parser made it:
/// `--help` (the text `help` makes) and `--version` go to `out`, the settings to `run`, and an
/// error becomes its line on `err`. Returns the exit status: 0 done, 1 an input error, 2 a
/// usage error.
pub fn main_with<A>(
    program: &str,
    command: Result<Command<A>, Error>,
    help: fn() -> String,
    run: impl FnOnce(A) -> Result<(), Error>,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> u8 {
    // A closed stdout (`--help | head -1`) is no error of the command line's.
    let done = command.and_then(|command| match command {
        Command::Help => {
            let _ = write!(out, "{}", help());
            Ok(())
        }
        Command::Version => {
            let _ = writeln!(out, "{}", version(program));
            Ok(())
        }
        Command::Run(settings) => run(settings),
    });
    match done {
        Ok(()) => 0,
        Err(e) => {
            let _ = writeln!(err, "{}", e.line(program));
            e.status()
        }
    }
}

/// `flag: expected WHAT, got "VALUE"`.
pub fn bad_value(flag: &str, what: impl Display, value: &str) -> Error {
    usage(format!("{flag}: expected {what}, got {value:?}"))
}

/// A whole number in `lo..=hi`.
pub fn whole<T>(flag: &str, value: &str, lo: T, hi: T) -> Result<T, Error>
where
    T: FromStr + PartialOrd + Display,
{
    match value.parse::<T>() {
        Ok(n) if n >= lo && n <= hi => Ok(n),
        _ => Err(bad_value(
            flag,
            format_args!("a whole number from {lo} to {hi}"),
            value,
        )),
    }
}

/// A whole number in `lo..=hi`, or `off` (`None`).
pub fn whole_or_off<T>(flag: &str, value: &str, lo: T, hi: T) -> Result<Option<T>, Error>
where
    T: FromStr + PartialOrd + Display,
{
    if is_off(value) {
        return Ok(None);
    }
    match value.parse::<T>() {
        Ok(n) if n >= lo && n <= hi => Ok(Some(n)),
        _ => Err(bad_value(
            flag,
            format_args!("a whole number from {lo} to {hi}, or off"),
            value,
        )),
    }
}

/// A number in `lo..=hi`.
pub fn number(flag: &str, value: &str, lo: f32, hi: f32) -> Result<f32, Error> {
    match value.parse::<f32>() {
        Ok(x) if (lo..=hi).contains(&x) => Ok(x),
        _ => Err(bad_value(
            flag,
            format_args!("a number from {lo} to {hi}"),
            value,
        )),
    }
}

/// A number in `lo..=hi`, or `off` (`None`).
pub fn number_or_off(flag: &str, value: &str, lo: f32, hi: f32) -> Result<Option<f32>, Error> {
    if is_off(value) {
        return Ok(None);
    }
    match value.parse::<f32>() {
        Ok(x) if (lo..=hi).contains(&x) => Ok(Some(x)),
        _ => Err(bad_value(
            flag,
            format_args!("a number from {lo} to {hi}, or off"),
            value,
        )),
    }
}

/// A finite number above 0, or `off` (`None`).
pub fn positive_or_off(flag: &str, value: &str) -> Result<Option<f32>, Error> {
    if is_off(value) {
        return Ok(None);
    }
    match value.parse::<f32>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(Some(x)),
        _ => Err(bad_value(flag, "a number above 0, or off", value)),
    }
}

/// `off` or `none`, in any case.
pub fn is_off(value: &str) -> bool {
    value.eq_ignore_ascii_case("off") || value.eq_ignore_ascii_case("none")
}

/// `on` or `off`.
pub fn on_off(flag: &str, value: &str) -> Result<bool, Error> {
    one_of(flag, value, &[("on", true), ("off", false)])
}

/// One of the named `choices`.
pub fn one_of<T: Copy>(flag: &str, value: &str, choices: &[(&str, T)]) -> Result<T, Error> {
    choices
        .iter()
        .find(|c| c.0 == value)
        .map(|c| c.1)
        .ok_or_else(|| {
            let names: Vec<&str> = choices.iter().map(|c| c.0).collect();
            bad_value(flag, either(&names), value)
        })
}

/// `a`, `a or b`, `a, b or c`.
pub fn either(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => one.to_string(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

/// A comma-separated list of items, each parsed by `item` (an empty one is refused by `item`
/// like any other bad value).
pub fn list<T>(value: &str, item: impl Fn(&str) -> Result<T, Error>) -> Result<Vec<T>, Error> {
    value.split(',').map(|s| item(s.trim())).collect()
}

/// `WxH`, each side from 1 to `max`, or `off` (`None`).
pub fn size_or_off(flag: &str, value: &str, max: u32) -> Result<Option<(u32, u32)>, Error> {
    if is_off(value) {
        return Ok(None);
    }
    let side = |s: &str| s.parse::<u32>().ok().filter(|n| (1..=max).contains(n));
    value
        .split_once('x')
        .and_then(|(w, h)| Some(Some((side(w)?, side(h)?))))
        .ok_or_else(|| {
            bad_value(
                flag,
                format_args!("WIDTHxHEIGHT (160x108, say), each side 1 to {max}, or off"),
                value,
            )
        })
}

/// Checks a program's `--help` against its parser: every group's heading in order, every line
/// within [`COLUMNS`], every option listed with its value; a default shown as a value changes
/// nothing when given; the ranges the help states (`1 to 16384`) are the ones the parser takes,
/// both ends in and one past either out. `needs` names what an option needs beside it to be
/// taken; `sample` gives a value for an option whose default is said in words.
#[cfg(test)]
pub fn check_help<T: PartialEq + std::fmt::Debug>(
    groups: &[Group],
    help: &str,
    parse: impl Fn(&[&str]) -> Result<T, Error>,
    needs: impl Fn(&str) -> Vec<&'static str>,
    sample: impl Fn(&str) -> &'static str,
) {
    let mut from = 0;
    for g in groups {
        let heading = format!("\n{}:\n", g.title);
        from += help[from..]
            .find(&heading)
            .unwrap_or_else(|| panic!("no heading {:?} after byte {from}", g.title));
    }
    for line in help.lines() {
        assert!(line.chars().count() <= COLUMNS, "too wide: {line:?}");
    }
    for flag in groups.iter().flat_map(|g| g.flags) {
        let listed = format!("  {}  ", flag.synopsis());
        assert!(
            help.lines().any(|l| l.starts_with(&listed)),
            "{} is not listed",
            flag.name
        );
        if flag.value.is_empty() {
            continue;
        }
        let given = |value: &str| {
            let mut line = needs(flag.name);
            line.extend([flag.name, value]);
            (parse(&line), line.join(" "))
        };
        match flag.default {
            Default::Value(d) => {
                let (with, line) = given(d);
                let without = parse(&needs(flag.name));
                assert!(with.is_ok(), "{line}: {with:?}");
                assert_eq!(
                    with, without,
                    "{line}: the default shown is not the default"
                );
            }
            Default::Words(_) => {
                let (with, line) = given(sample(flag.name));
                assert!(with.is_ok(), "{line}: {with:?}");
            }
            Default::None => panic!("{}: no default shown", flag.name),
        }
        let words: Vec<&str> = flag
            .help
            .split_whitespace()
            .map(|w| w.trim_end_matches([',', ';', ')']))
            .collect();
        for w in words.windows(3).filter(|w| w[1] == "to") {
            let (Ok(lo), Ok(hi)) = (w[0].parse::<i64>(), w[2].parse::<i64>()) else {
                continue;
            };
            for (n, ok) in [(lo, true), (hi, true), (lo - 1, false), (hi + 1, false)] {
                let value = if flag.value == "WxH" {
                    format!("{n}x{n}")
                } else {
                    n.to_string()
                };
                let (got, line) = given(&value);
                assert_eq!(got.is_ok(), ok, "{line}: {got:?}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GROUPS: &[Group] = &[
        Group {
            title: "Image",
            flags: &[
                Flag::new("--width", "W", "image width in pixels").default("720"),
                Flag::new(
                    "--fine-cones",
                    "on|off",
                    "a long description that has to wrap",
                )
                .default_is("off, as the words say"),
            ],
        },
        Group {
            title: "Other",
            flags: &[HELP, VERSION],
        },
    ];

    fn split_args(args: &[&str]) -> Result<Command<Options>, Error> {
        split("prog", GROUPS, args.iter().map(|s| s.to_string()))
    }

    #[test]
    fn splits_both_spellings_and_refuses_in_one_line() {
        assert_eq!(
            split_args(&["--width", "5", "--width=6"]),
            Ok(Command::Run(vec![
                ("--width", "5".to_string()),
                ("--width", "6".to_string())
            ]))
        );
        assert_eq!(split_args(&["--bogus", "-h"]), Ok(Command::Help));
        assert_eq!(split_args(&["-V"]), Ok(Command::Version));
        let cases = [
            (&["--width"][..], "--width: missing its value (--width W)"),
            (
                &["--width", "--fine-cones"],
                "--width: missing its value (--width W)",
            ),
            (
                &["--widht", "5"],
                "--widht: unknown option; did you mean --width?",
            ),
            (&["--zzz"], "--zzz: unknown option (prog --help lists them)"),
            (
                &["extra"],
                "\"extra\": unexpected argument (prog takes only options; prog --help lists them)",
            ),
            (&["--help=1"], "--help: takes no value"),
        ];
        for (args, want) in cases {
            match split_args(args) {
                Err(e) => {
                    assert_eq!(e.status(), 2, "{args:?}");
                    assert_eq!(e.message(), want, "{args:?}");
                }
                Ok(p) => panic!("{args:?} must be refused, got {p:?}"),
            }
        }
    }

    #[test]
    fn values_name_the_flag_the_range_and_the_value() {
        let msg = |r: Result<u32, Error>| r.unwrap_err().message().to_string();
        assert_eq!(
            msg(whole("--faces", "abc", 1, 16384)),
            "--faces: expected a whole number from 1 to 16384, got \"abc\""
        );
        assert_eq!(whole("--faces", "7", 1, 16384), Ok(7));
        assert_eq!(
            one_of("--m", "x", &[("a", 1), ("b", 2), ("c", 3)])
                .unwrap_err()
                .message(),
            "--m: expected a, b or c, got \"x\""
        );
        assert_eq!(positive_or_off("--d", "OFF"), Ok(None));
        assert!(positive_or_off("--d", "inf").is_err());
        assert_eq!(whole_or_off("--n", "off", 1, 9), Ok(None::<u32>));
        assert_eq!(size_or_off("--image", "16x9", 64), Ok(Some((16, 9))));
        assert_eq!(size_or_off("--image", "off", 64), Ok(None));
        assert!(size_or_off("--image", "16x0", 64).is_err());
        assert_eq!(list("1,2", |s| whole("--l", s, 1, 9)), Ok(vec![1u32, 2]));
        assert_eq!(
            list("1,,2", |s| whole("--l", s, 1u32, 9))
                .unwrap_err()
                .message(),
            "--l: expected a whole number from 1 to 9, got \"\""
        );
    }

    #[test]
    fn messages_fold_onto_one_line() {
        assert_eq!(
            one_line("a.hair: cannot read the file: No such file or directory (os error 2)"),
            "a.hair: cannot read the file: No such file or directory"
        );
        assert_eq!(
            one_line("x.usda: USD cannot open it: 'bad'\n'\n\t'Failed to open layer'\n"),
            "x.usda: USD cannot open it: 'bad' ' 'Failed to open layer'"
        );
        assert_eq!(one_line("two  spaces stay"), "two  spaces stay");
        assert_eq!(
            input("x\ny").line("prog"),
            "prog: x y",
            "the line is the program's name and the folded message"
        );
    }

    #[test]
    fn help_is_grouped_aligned_and_fits() {
        let text = help_text(GROUPS);
        assert!(text.starts_with("Image:\n  --width W"), "{text}");
        assert!(
            text.contains("image width in pixels (default: 720)"),
            "{text}"
        );
        assert!(text.contains("\nOther:\n  -h, --help"), "{text}");
        for line in text.lines() {
            assert!(line.chars().count() <= COLUMNS, "too wide: {line:?}");
        }
        // Every description starts in the same column.
        let columns: Vec<usize> = text
            .lines()
            .filter(|l| l.starts_with("  -"))
            .map(|l| {
                let after = 2 + l[2..].find("  ").unwrap();
                after + l[after..].len() - l[after..].trim_start().len()
            })
            .collect();
        assert!(columns.windows(2).all(|w| w[0] == w[1]), "{text}");
        assert_eq!(
            version("prog"),
            format!("prog (igloo {})", env!("CARGO_PKG_VERSION"))
        );
    }
}
