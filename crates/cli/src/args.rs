//! Value parsers shared by the commands, and clap's errors as one line.

use std::process::ExitCode;

/// `N` comma-separated finite numbers (`--pose 1,2,3,10,20,30`).
pub(crate) fn list<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("{text:?} is not {N} comma-separated numbers"));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{p:?} is not a finite number"))?;
    }
    Ok(out)
}

/// A finite number greater than 0.
pub(crate) fn positive(text: &str) -> Result<f64, String> {
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v > 0.0)
        .ok_or_else(|| format!("{text:?} is not a finite number greater than 0"))
}

/// A whole number of at least 1.
pub(crate) fn at_least_one(text: &str) -> Result<usize, String> {
    text.parse::<usize>()
        .ok()
        .filter(|v| *v >= 1)
        .ok_or_else(|| format!("{text:?} is not a whole number of at least 1"))
}

/// Help and version go to stdout with success; a usage error is one line on
/// stderr, as every other error of the program, with exit code 1.
pub(crate) fn report_parse_error(e: &clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        // Printing can only fail on a closed stdout; nothing to report then.
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    eprintln!("{}", one_line(&e.render().to_string()));
    ExitCode::FAILURE
}

/// clap's message without its usage block and tips, on one line.
fn one_line(rendered: &str) -> String {
    let body = rendered.split("\n\nUsage:").next().unwrap_or(rendered);
    let mut line = body
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("tip:"))
        .collect::<Vec<_>>()
        .join(" ");
    if !line.starts_with("error:") {
        line = format!("error: {line}");
    }
    format!("{line} (--help shows the usage)")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_take_exactly_n_finite_numbers() {
        assert_eq!(list::<3>("1, 2,3.5"), Ok([1.0, 2.0, 3.5]));
        assert!(list::<3>("1,2").is_err());
        assert!(list::<2>("1,nan").is_err());
        assert!(list::<2>("1,x").is_err());
        assert!(positive("0").is_err() && positive("inf").is_err());
        assert_eq!(positive("0.5"), Ok(0.5));
        assert!(at_least_one("0").is_err() && at_least_one("-3").is_err());
    }

    #[test]
    fn a_multi_line_message_becomes_one_line() {
        let m = "error: the following required arguments were not provided:\n  <IMAGE>\n\nUsage: sonoservo extract <IMAGE>\n\nFor more information, try '--help'.\n";
        assert_eq!(
            one_line(m),
            "error: the following required arguments were not provided: <IMAGE> (--help shows the usage)"
        );
        let t = "error: unexpected argument '--x' found\n\n  tip: to pass '--x' as a value, use '-- --x'\n\nUsage: a\n";
        assert_eq!(
            one_line(t),
            "error: unexpected argument '--x' found (--help shows the usage)"
        );
    }
}
