//! `navfi bits`: how values are held in a format.

use crate::commands::parse_format;
use crate::exit::input;
use navfi_core::Format;
use serde::Serialize;
use serde_json::Value;

/// Arguments of `navfi bits`.
#[derive(clap::Args)]
pub struct Args {
    /// The format: Q(s,i,f), qS.I.F, sign-magnitude Q(1,i,f,sm) or sm1.I.F, fp32, fp16 or
    /// bf16.
    #[arg(value_parser = parse_format)]
    format: Format,
    /// Values to encode (nearest, ties to even), e.g. 0.7 -3.25 1e-3 inf nan (put `--` before
    /// values such as -inf that are not plain numbers); with --words,
    /// words to decode (0x.. hex, 0b.. binary or decimal).
    #[arg(required = true, allow_negative_numbers = true)]
    values: Vec<String>,
    /// Read VALUEs as stored words rather than real numbers.
    #[arg(long)]
    words: bool,
    /// Print one JSON array instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Encoding {
    format: String,
    /// The value given (a number, or "nan"/"inf"/"-inf"); null with --words.
    value: Value,
    /// The word as "0x..", as many hex digits as the format needs.
    word: String,
    /// The word in binary, fields separated by `_` (high to low).
    binary: String,
    /// Each field's bits, by name.
    fields: serde_json::Map<String, Value>,
    /// The decoded value (a number, or "nan"/"inf"/"-inf").
    decoded: Value,
    /// Whether the value lay outside the format's range and was saturated (fixed point) or
    /// overflowed to infinity (floats).
    saturated: bool,
    /// What the encoding did that a reader may not expect (NaN in fixed point), if anything.
    #[serde(skip_serializing_if = "Option::is_none")]
    note: Option<&'static str>,
}

/// Prints the encoding of every value.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let format = args.format;
    let mut rows = Vec::with_capacity(args.values.len());
    for text in &args.values {
        let (value, word) = if args.words {
            let word = parse_word(text).ok_or_else(|| {
                input(format!(
                    "VALUE `{text}` is not a word (0x.., 0b.. or decimal)"
                ))
            })?;
            if word & !format.word_mask() != 0 {
                return Err(input(format!(
                    "VALUE `{text}` does not fit the {} bits of {format}",
                    format.bits()
                )));
            }
            (None, word)
        } else {
            let value: f32 = text
                .parse()
                .map_err(|_| input(format!("VALUE `{text}` is not a number")))?;
            (Some(value), format.encode(value))
        };
        rows.push(describe(format, value, word));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    for row in &rows {
        let fields: Vec<String> = row
            .fields
            .iter()
            .map(|(name, bits)| format!("{name} {}", bits.as_str().unwrap_or_default()))
            .collect();
        let value = match &row.value {
            Value::Null => String::new(),
            v => format!("{} -> ", show(v)),
        };
        println!(
            "{}: {value}{}  {}  ({})  = {}{}",
            row.format,
            row.word,
            row.binary,
            fields.join(", "),
            show(&row.decoded),
            if row.saturated { "  (saturated)" } else { "" },
        );
        if let Some(note) = row.note {
            println!("  note: {note}");
        }
    }
    Ok(())
}

fn describe(format: Format, value: Option<f32>, word: u32) -> Encoding {
    let fields = format.fields();
    let binary: Vec<String> = fields
        .iter()
        .map(|f| format!("{:0width$b}", f.extract(word), width = f.width as usize))
        .collect();
    let decoded = format.decode_f64(word);
    let fixed = matches!(format, Format::Fixed(_));
    let saturated = value.is_some_and(|v| {
        (v.is_infinite() && fixed)
            || (v.is_finite()
                && ((v as f64) > format.max_value() || (v as f64) < format.min_value()))
    });
    let note = (fixed && value.is_some_and(f32::is_nan))
        .then_some("NaN has no fixed-point word: it is stored as 0");
    Encoding {
        format: format.to_string(),
        value: value.map_or(Value::Null, |v| number(shortest(v))),
        word: format!(
            "0x{word:0digits$X}",
            digits = format.bits().div_ceil(4) as usize
        ),
        binary: binary.join("_"),
        fields: fields
            .iter()
            .zip(&binary)
            .map(|(f, bits)| (f.kind.name().to_string(), Value::String(bits.clone())))
            .collect(),
        decoded: number(decoded),
        saturated,
        note,
    }
}

/// The shortest decimal that reads back as `x`, widened: 0.7 stays 0.7 in the output.
fn shortest(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(x as f64)
}

/// A JSON number, or a string for values JSON cannot hold.
fn number(x: f64) -> Value {
    if x.is_nan() {
        Value::from("nan")
    } else if x.is_infinite() {
        Value::from(if x > 0.0 { "inf" } else { "-inf" })
    } else {
        Value::from(x)
    }
}

fn show(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn parse_word(text: &str) -> Option<u32> {
    let text = text.trim().to_ascii_lowercase();
    if let Some(hex) = text.strip_prefix("0x") {
        u32::from_str_radix(&hex.replace('_', ""), 16).ok()
    } else if let Some(binary) = text.strip_prefix("0b") {
        u32::from_str_radix(&binary.replace('_', ""), 2).ok()
    } else {
        text.parse().ok()
    }
}
