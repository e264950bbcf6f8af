//! The text form of a [`FaultSpec`]: `MODEL[:key=value]...`.

use super::{
    BitErrorRate, BitSelector, FaultAmount, FaultModel, FaultSpec, Persistence, SitePattern, Timing,
};
use crate::error::Error;
use crate::format::FieldKind;
use std::fmt;
use std::str::FromStr;

const KEYS: &str = "ber, count, bits, site, mode, episode, step";

/// Parses `MODEL[:key=value]...`:
///
/// - `MODEL`: `flip`, `stuck0` or `stuck1`;
/// - `ber=P` (0 to 1) or `count=N`, exactly one of them;
/// - `bits=all|sign|integer|fraction|exponent|mantissa|N[,N]...` (default `all`);
/// - `site=PATTERN` (default `*`; see [`SitePattern`]);
/// - `mode=transient-1|transient-m|permanent` (default: `transient-m` for a flip,
///   `permanent` for stuck-at);
/// - `episode=K` or `step=K` or `step=every` (default: static, before the run).
///
/// Errors name the key at fault (`model` for the leading word).
impl FromStr for FaultSpec {
    type Err = Error;

    fn from_str(spec: &str) -> Result<Self, Error> {
        let bad = |key: &str, reason: String| Error::BadFaultSpec {
            spec: spec.to_string(),
            key: key.to_string(),
            reason,
        };
        let mut parts = spec.trim().split(':');
        let model_text = parts.next().unwrap_or_default().trim();
        let model = match model_text.to_ascii_lowercase().as_str() {
            "flip" | "bitflip" | "bit-flip" => FaultModel::BitFlip,
            "stuck0" | "stuck-at-0" => FaultModel::StuckAt0,
            "stuck1" | "stuck-at-1" => FaultModel::StuckAt1,
            _ => {
                return Err(bad(
                    "model",
                    format!("`{model_text}` is not flip, stuck0 or stuck1"),
                ));
            }
        };
        let mut amount = None;
        let mut bits = None;
        let mut sites = None;
        let mut persistence = None;
        let mut timing = None;
        let mut seen: Vec<&str> = Vec::new();
        for part in parts {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| bad(part, "expected key=value".into()))?;
            let (key, value) = (key.trim(), value.trim());
            if seen.contains(&key) {
                return Err(bad(key, "given twice".into()));
            }
            seen.push(key);
            let number = |what: &str| {
                value
                    .parse::<u64>()
                    .map_err(|_| bad(key, format!("`{value}` is not {what}")))
            };
            match key {
                "ber" | "count" if amount.is_some() => {
                    return Err(bad(key, "give either ber or count, not both".into()));
                }
                "ber" => {
                    let p: f64 = value
                        .parse()
                        .map_err(|_| bad(key, format!("`{value}` is not a number")))?;
                    let rate = BitErrorRate::new(p).map_err(|e| bad(key, e.to_string()))?;
                    amount = Some(FaultAmount::Ber(rate));
                }
                "count" => amount = Some(FaultAmount::Count(number("a whole number")?)),
                "bits" => bits = Some(parse_bits(value).map_err(|reason| bad(key, reason))?),
                "site" => {
                    if value.is_empty() {
                        return Err(bad(key, "empty pattern".into()));
                    }
                    sites = Some(SitePattern::new(value));
                }
                "mode" => {
                    persistence = Some(match value.to_ascii_lowercase().as_str() {
                        "transient-1" | "t1" => Persistence::OneRead,
                        "transient-m" | "tm" => Persistence::Memory,
                        "permanent" => Persistence::Permanent,
                        _ => {
                            return Err(bad(
                                key,
                                format!("`{value}` is not transient-1, transient-m or permanent"),
                            ));
                        }
                    })
                }
                "episode" | "step" if timing.is_some() => {
                    return Err(bad(key, "give either episode or step, not both".into()));
                }
                "episode" => timing = Some(Timing::AtEpisode(number("an episode number")?)),
                "step" if value == "every" => timing = Some(Timing::EveryStep),
                "step" => timing = Some(Timing::AtStep(number("a step number or `every`")?)),
                _ => return Err(bad(key, format!("unknown key (known: {KEYS})"))),
            }
        }
        let amount = amount.ok_or_else(|| bad("ber", "give ber=P or count=N".into()))?;
        let mut fault = FaultSpec::new(model, amount)
            .with_bits(bits.unwrap_or(BitSelector::All))
            .with_sites(sites.unwrap_or_else(SitePattern::any))
            .with_timing(timing.unwrap_or(Timing::Static));
        if let Some(persistence) = persistence {
            fault = fault
                .with_persistence(persistence)
                .map_err(|e| bad("mode", e.to_string()))?;
        }
        Ok(fault)
    }
}

fn parse_bits(value: &str) -> Result<BitSelector, String> {
    Ok(match value.to_ascii_lowercase().as_str() {
        "all" => BitSelector::All,
        "sign" => BitSelector::Field(FieldKind::Sign),
        "integer" => BitSelector::Field(FieldKind::Integer),
        "fraction" => BitSelector::Field(FieldKind::Fraction),
        "exponent" => BitSelector::Field(FieldKind::Exponent),
        "mantissa" => BitSelector::Field(FieldKind::Mantissa),
        list => {
            let mut positions = list
                .split(',')
                .map(|p| {
                    p.trim().parse::<u32>().map_err(|_| {
                        format!(
                            "`{}` is not all, sign, integer, fraction, exponent, mantissa \
                             or a bit position",
                            p.trim()
                        )
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            positions.sort_unstable();
            positions.dedup();
            BitSelector::Positions(positions)
        }
    })
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, out: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(out, "{}", self.model)?;
        match self.amount {
            FaultAmount::Ber(rate) => write!(out, ":ber={}", rate.value())?,
            FaultAmount::Count(n) => write!(out, ":count={n}")?,
        }
        match &self.bits {
            BitSelector::All => {}
            BitSelector::Field(kind) => write!(out, ":bits={}", kind.name())?,
            BitSelector::Positions(list) => {
                let list: Vec<String> = list.iter().map(u32::to_string).collect();
                write!(out, ":bits={}", list.join(","))?;
            }
        }
        if self.sites.as_str() != "*" {
            write!(out, ":site={}", self.sites.as_str())?;
        }
        if self.persistence != self.model.default_persistence() {
            write!(out, ":mode={}", self.persistence)?;
        }
        match self.timing {
            Timing::Static => {}
            Timing::AtEpisode(k) => write!(out, ":episode={k}")?,
            Timing::AtStep(k) => write!(out, ":step={k}")?,
            Timing::EveryStep => write!(out, ":step=every")?,
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_examples_of_the_issue_parse() {
        let spec: FaultSpec = "flip:ber=0.01:episode=900".parse().unwrap();
        assert_eq!(spec.model(), FaultModel::BitFlip);
        assert_eq!(
            spec.amount(),
            FaultAmount::Ber(BitErrorRate::new(0.01).unwrap())
        );
        assert_eq!(spec.timing(), Timing::AtEpisode(900));
        assert_eq!(spec.persistence(), Persistence::Memory);
        let spec: FaultSpec = "stuck1:ber=0.002".parse().unwrap();
        assert_eq!(spec.persistence(), Persistence::Permanent);
        assert_eq!(spec.timing(), Timing::Static);
    }

    #[test]
    fn every_key_parses() {
        let spec: FaultSpec = "flip:count=3:bits=7,0,3:site=fc*:mode=transient-1:step=every"
            .parse()
            .unwrap();
        assert_eq!(spec.amount(), FaultAmount::Count(3));
        assert_eq!(spec.bits(), &BitSelector::Positions(vec![0, 3, 7]));
        assert!(spec.sites().matches("fc2.weights"));
        assert_eq!(spec.persistence(), Persistence::OneRead);
        assert_eq!(spec.timing(), Timing::EveryStep);
        let spec: FaultSpec = "stuck0:ber=1e-3:bits=integer:step=40".parse().unwrap();
        assert_eq!(spec.bits(), &BitSelector::Field(FieldKind::Integer));
        assert_eq!(spec.timing(), Timing::AtStep(40));
    }

    #[test]
    fn errors_name_the_key() {
        for (text, key) in [
            ("zap:ber=0.1", "model"),
            ("flip", "ber"),
            ("flip:ber=2", "ber"),
            ("flip:ber=x", "ber"),
            ("flip:count=-1", "count"),
            ("flip:ber=0.1:count=2", "count"),
            ("flip:ber=0.1:bits=top", "bits"),
            ("flip:ber=0.1:mode=forever", "mode"),
            ("flip:ber=0.1:mode=permanent", "mode"),
            ("flip:ber=0.1:episode=1:step=2", "step"),
            ("flip:ber=0.1:colour=red", "colour"),
            ("flip:ber=0.1:ber=0.2", "ber"),
            ("flip:ber=0.1:site=", "site"),
            ("flip:ber=0.1:episode", "episode"),
        ] {
            match text.parse::<FaultSpec>() {
                Err(Error::BadFaultSpec { key: got, .. }) => assert_eq!(got, key, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
    }

    #[test]
    fn display_is_canonical_and_round_trips() {
        for text in [
            "flip:ber=0.01:episode=900",
            "stuck1:ber=0.002",
            "stuck0:count=5:bits=sign:site=fc2.*:mode=transient-1:step=every",
            "flip:count=1:bits=0,7:mode=transient-1:step=3",
            "flip:ber=0.0000001",
        ] {
            let spec: FaultSpec = text.parse().unwrap();
            assert_eq!(spec.to_string(), text);
            assert_eq!(spec.to_string().parse::<FaultSpec>().unwrap(), spec);
        }
        let json = serde_json::to_string(&"flip:ber=0.5".parse::<FaultSpec>().unwrap()).unwrap();
        assert_eq!(json, "\"flip:ber=0.5\"");
    }
}
