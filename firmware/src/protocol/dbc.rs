//! `biped.dbc`, generated: [`write()`] prints the DBC text of [`MESSAGES`], the nodes and
//! the value tables, so the file is never edited by hand. `tests/protocol_dbc.rs` checks
//! that the committed `firmware/biped.dbc` is exactly this text; after a protocol change
//! rewrite it with
//!
//! ```text
//! BIPED_REGENERATE_DBC=1 cargo test -p biped-firmware --test protocol_dbc
//! ```
//!
//! No allocation: the text goes straight to any [`fmt::Write`]. Numbers are printed as
//! exact decimals (a range is `raw × factor + offset` computed in decimal, so
//! `2047 × 0.04` is `81.88`, not the `81.880005` of f32 arithmetic).

use core::fmt::{self, Write};

use super::signal::{MessageSpec, SignalDoc, SignalSpec};
use super::{Node, MESSAGES};

/// The file's general comment (`CM_ "..."`).
const GENERAL_COMMENT: &str = "Biped CAN protocol: main MCU, four joint servos, torso IMU. \
    Classical CAN, 1 Mbit/s, standard 11-bit ids, Intel byte order. Generated from \
    firmware/src/protocol (protocol::dbc::write); regenerate with BIPED_REGENERATE_DBC=1 \
    cargo test -p biped-firmware --test protocol_dbc.";

/// The DBC header: version, the new-symbols list and the (empty) bit timing.
const HEADER: &str = "VERSION \"1.0\"\n\nNS_ :\n\tNS_DESC_\n\tCM_\n\tBA_DEF_\n\tBA_\n\tVAL_\n\
    \tBA_DEF_DEF_\n\nBS_:\n\n";

/// The attribute definitions: the messages' cycle time and the bus type.
const ATTRIBUTE_DEFINITIONS: &str = "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n\
    BA_DEF_ \"BusType\" STRING ;\n\
    BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\n\
    BA_DEF_DEF_ \"BusType\" \"CAN\";\n\
    BA_ \"BusType\" \"CAN\";\n";

/// Writes the DBC describing every message of [`MESSAGES`]: nodes (`BU_`), messages and
/// signals (`BO_`, `SG_`), comments (`CM_`), cycle times (`BA_ "GenMsgCycleTime"`) and
/// value tables (`VAL_`). Fails only if `out` does.
pub fn write(out: &mut impl Write) -> fmt::Result {
    out.write_str(HEADER)?;
    out.write_str("BU_:")?;
    for node in Node::ALL {
        write!(out, " {}", node.dbc_name())?;
    }
    out.write_str("\n\n")?;
    for message in MESSAGES {
        write_message(out, message)?;
    }

    out.write_str("CM_ ")?;
    write_quoted(out, GENERAL_COMMENT)?;
    out.write_str(";\n")?;
    for node in Node::ALL {
        write!(out, "CM_ BU_ {} ", node.dbc_name())?;
        write_quoted(out, node.dbc_comment())?;
        out.write_str(";\n")?;
    }
    for message in MESSAGES {
        write!(out, "CM_ BO_ {} \"", message.id)?;
        write_message_comment(out, message)?;
        out.write_str("\";\n")?;
        for (signal, doc) in documented(message).filter(|(_, doc)| !doc.comment.is_empty()) {
            write!(out, "CM_ SG_ {} {} ", message.id, signal.name)?;
            write_quoted(out, doc.comment)?;
            out.write_str(";\n")?;
        }
    }

    out.write_str(ATTRIBUTE_DEFINITIONS)?;
    for message in MESSAGES {
        writeln!(
            out,
            "BA_ \"GenMsgCycleTime\" BO_ {} {};",
            message.id, message.cycle_time_ms
        )?;
    }

    for message in MESSAGES {
        for (signal, doc) in documented(message).filter(|(_, doc)| !doc.values.is_empty()) {
            write!(out, "VAL_ {} {}", message.id, signal.name)?;
            for (code, name) in doc.values {
                write!(out, " {code} ")?;
                write_quoted(out, name)?;
            }
            out.write_str(" ;\n")?;
        }
    }
    Ok(())
}

/// Each signal of `message` with its [`SignalDoc`] (`signals!` makes the two lists the
/// same length).
fn documented(message: &MessageSpec) -> impl Iterator<Item = (&SignalSpec, &SignalDoc)> {
    message.signals.iter().zip(message.signal_docs)
}

/// `BO_ id name: dlc sender` and its `SG_` lines, then a blank line.
fn write_message(out: &mut impl Write, message: &MessageSpec) -> fmt::Result {
    writeln!(
        out,
        "BO_ {} {}: {} {}",
        message.id,
        message.name,
        message.dlc,
        message.sender.dbc_name()
    )?;
    for signal in message.signals {
        write_signal(out, signal, message)?;
    }
    out.write_str("\n")
}

/// ` SG_ name : start|len@1± (factor,offset) [min|max] "unit" receivers`.
fn write_signal(out: &mut impl Write, signal: &SignalSpec, message: &MessageSpec) -> fmt::Result {
    let sign = if signal.signed { '-' } else { '+' };
    write!(
        out,
        " SG_ {} : {}|{}@1{sign} (",
        signal.name, signal.start, signal.len
    )?;
    write_number(out, Decimal::from_f32(signal.factor), signal.factor)?;
    out.write_str(",")?;
    write_number(out, Decimal::from_f32(signal.offset), signal.offset)?;
    out.write_str(") [")?;
    write_physical(out, signal, signal.raw_min)?;
    out.write_str("|")?;
    write_physical(out, signal, signal.raw_max)?;
    out.write_str("] ")?;
    write_quoted(out, signal.unit)?;
    out.write_str(" ")?;
    if message.receivers.is_empty() {
        // The DBC's placeholder for "no receiver".
        out.write_str("Vector__XXX")?;
    }
    for (i, node) in message.receivers.iter().enumerate() {
        if i > 0 {
            out.write_str(",")?;
        }
        out.write_str(node.dbc_name())?;
    }
    out.write_str("\n")
}

/// The physical value of `raw`, `raw × factor + offset`, as an exact decimal.
fn write_physical(out: &mut impl Write, signal: &SignalSpec, raw: i32) -> fmt::Result {
    let exact = Decimal::from_f32(signal.factor)
        .and_then(|factor| factor.times(i64::from(raw)))
        .and_then(|scaled| scaled.plus(Decimal::from_f32(signal.offset)?));
    write_number(out, exact, raw as f32 * signal.factor + signal.offset)
}

/// `exact` if there is one, else the f32 as Rust prints it (only for values no signal of
/// this protocol has: non-finite, or with more digits than an i64 holds).
fn write_number(out: &mut impl Write, exact: Option<Decimal>, fallback: f32) -> fmt::Result {
    match exact {
        Some(decimal) => write!(out, "{decimal}"),
        None => write!(out, "{fallback}"),
    }
}

/// A message's comment with its placeholders filled in for the message's sender (see
/// [`MessageSpec::comment`]): `{node}` is `node 1 (SERVO_HIP_LEFT)`, `{joint}` the
/// number of the joint the sender drives. Unknown placeholders are written as they are.
fn write_message_comment(out: &mut impl Write, message: &MessageSpec) -> fmt::Result {
    let sender = message.sender;
    let mut rest = message.comment;
    while let Some((text, after)) = rest.split_once('{') {
        write_text(out, text)?;
        let (key, tail) = after.split_once('}').unwrap_or((after, ""));
        match (key, sender.joint()) {
            ("node", _) => write!(out, "node {} ({})", sender.id(), sender.dbc_name())?,
            ("joint", Some(joint)) => write!(out, "{}", joint.number())?,
            _ => {
                out.write_char('{')?;
                write_text(out, key)?;
                out.write_char('}')?;
            }
        }
        rest = tail;
    }
    write_text(out, rest)
}

/// `"text"`, see [`write_text`].
fn write_quoted(out: &mut impl Write, text: &str) -> fmt::Result {
    out.write_char('"')?;
    write_text(out, text)?;
    out.write_char('"')
}

/// The inside of a DBC string. It cannot hold a double quote, so one becomes `'`.
fn write_text(out: &mut impl Write, text: &str) -> fmt::Result {
    for c in text.chars() {
        out.write_char(if c == '"' { '\'' } else { c })?;
    }
    Ok(())
}

/// An exact decimal, `mantissa × 10^-scale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Decimal {
    mantissa: i64,
    scale: u32,
}

impl Decimal {
    /// The decimal that Rust prints for `value` (the shortest one that reads back as the
    /// same f32: `0.04`, not `0.039999999`). `None` if it is not finite or has more than
    /// 18 significant digits.
    fn from_f32(value: f32) -> Option<Decimal> {
        let mut digits = DecimalDigits::default();
        write!(digits, "{value}").ok()?;
        Some(digits.value)
    }

    /// `self × factor`, `None` on overflow.
    fn times(self, factor: i64) -> Option<Decimal> {
        Some(Decimal {
            mantissa: self.mantissa.checked_mul(factor)?,
            scale: self.scale,
        })
    }

    /// `self + other`, `None` on overflow.
    fn plus(self, other: Decimal) -> Option<Decimal> {
        let scale = self.scale.max(other.scale);
        let a = self
            .mantissa
            .checked_mul(10i64.checked_pow(scale - self.scale)?)?;
        let b = other
            .mantissa
            .checked_mul(10i64.checked_pow(scale - other.scale)?)?;
        Some(Decimal {
            mantissa: a.checked_add(b)?,
            scale,
        })
    }
}

impl fmt::Display for Decimal {
    /// Plain decimal notation without trailing zeros: `81.88`, `-128`, `0.0001`, `0`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (mut magnitude, mut scale) = (self.mantissa.unsigned_abs(), self.scale);
        while scale > 0 && magnitude % 10 == 0 {
            magnitude /= 10;
            scale -= 1;
        }
        if self.mantissa < 0 && magnitude != 0 {
            f.write_str("-")?;
        }
        let Some(unit) = 10u64.checked_pow(scale) else {
            return Err(fmt::Error);
        };
        write!(f, "{}", magnitude / unit)?;
        if scale > 0 {
            write!(f, ".{:0width$}", magnitude % unit, width = scale as usize)?;
        }
        Ok(())
    }
}

/// Reads the text of a formatted f32 (digits, at most one `.`, a leading `-`) into a
/// [`Decimal`] as it is written; anything else, or too many digits, is an error.
#[derive(Default)]
struct DecimalDigits {
    value: Decimal,
    negative: bool,
    fraction: bool,
}

impl Write for DecimalDigits {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for c in s.chars() {
            match c {
                '-' if !self.negative && self.value.mantissa == 0 && !self.fraction => {
                    self.negative = true;
                }
                '.' if !self.fraction => self.fraction = true,
                _ => {
                    let digit = i64::from(c.to_digit(10).ok_or(fmt::Error)?);
                    let digit = if self.negative { -digit } else { digit };
                    self.value.mantissa = self
                        .value
                        .mantissa
                        .checked_mul(10)
                        .and_then(|m| m.checked_add(digit))
                        .ok_or(fmt::Error)?;
                    if self.fraction {
                        self.value.scale += 1;
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decimal(value: f32) -> Option<(i64, u32)> {
        Decimal::from_f32(value).map(|d| (d.mantissa, d.scale))
    }

    #[test]
    fn decimals_read_as_printed() {
        assert_eq!(decimal(0.04), Some((4, 2)));
        assert_eq!(decimal(1.0), Some((1, 0)));
        assert_eq!(decimal(-0.0001), Some((-1, 4)));
        assert_eq!(decimal(0.0), Some((0, 0)));
        assert_eq!(decimal(f32::NAN), None);
        assert_eq!(decimal(f32::INFINITY), None);
        // 39 digits do not fit an i64.
        assert_eq!(decimal(f32::MAX), None);
    }

    #[test]
    fn decimals_print_exactly() {
        let print = |d: Decimal| {
            let mut s = heapless::String::<32>::new();
            write!(s, "{d}").unwrap();
            s
        };
        let factor = Decimal::from_f32(0.04).unwrap();
        assert_eq!(print(factor.times(2047).unwrap()), "81.88");
        assert_eq!(print(factor.times(-2047).unwrap()), "-81.88");
        assert_eq!(print(factor.times(0).unwrap()), "0");
        assert_eq!(print(factor.times(25).unwrap()), "1");
        let offset = Decimal::from_f32(-0.5).unwrap();
        assert_eq!(
            print(factor.times(3).unwrap().plus(offset).unwrap()),
            "-0.38"
        );
        assert_eq!(print(Decimal::from_f32(0.0001).unwrap()), "0.0001");
        assert_eq!(factor.times(i64::MAX), None);
    }
}
