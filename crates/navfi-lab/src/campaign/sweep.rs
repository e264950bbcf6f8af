//! A `[[sweep]]` table into points: the product of its axes (format, model, amount, mode,
//! bits, site, injection time), each site pattern checked against the system's sites.

use super::file::{OneOrMany, Source, StepValue, SweepTable, at};
use super::{Axes, GridAgent, GridWorldSystem, Mitigation, Point, Stage, System, no_mitigation};
use crate::error::Result;
use navfi_core::{
    BitErrorRate, BitSelector, Chip, FaultAmount, FaultModel, FaultSpec, Format, LowVoltage,
    Persistence, SRAM_65NM, SitePattern, Timing,
};
use navfi_nn::guard::{PROFILE_PREFIX, asks_for_profile, profile_part};
use navfi_rl::FaultSchedule;
use std::ops::Range;
use toml::Spanned;

/// The points of one sweep, in axis order (format, model, amount, mode, bits, site, time),
/// before the mitigation axis multiplies them.
/// `run` is how long a training trial runs (episodes, steps; `None` where not known): a
/// fault timed past it is refused. A `format` axis (Grid World only) repeats the other axes
/// for the policy in each format, the points keyed `fault@format` and paired across formats
/// (one seed key).
///
/// `room`: how many more points the campaign may take (see [`super::MAX_POINTS`]); a sweep
/// whose axes multiply past it is refused before its points are made.
pub(super) fn points(
    sweep: &Spanned<SweepTable>,
    stage: Stage,
    guarded: bool,
    system: &System,
    run: (Option<u64>, Option<u64>),
    room: usize,
    source: &Source,
) -> Result<Vec<Point>> {
    let table = sweep.get_ref();
    refuse_empty_axes(table, source)?;
    let Some(axis) = &table.format else {
        return points_of(sweep, stage, guarded, system, run, room, source);
    };
    let System::GridWorld(grid) = system else {
        return Err(source.error(
            axis.span(),
            "sweep.format: only Grid World campaigns take a format axis (a drone policy's formats are its file's)",
        ));
    };
    if let GridAgent::Imported(imported) = &grid.agent
        && !imported.policy.ends_with(".onnx")
    {
        return Err(source.error(
            axis.span(),
            "sweep.format: a policy file keeps the formats navfi import chose; give the .onnx model for a format axis",
        ));
    }
    let mut points = Vec::new();
    let formats = axis.get_ref().to_vec();
    let room = room / formats.len().max(1);
    for word in formats {
        let format: Format = word
            .parse()
            .map_err(|e| source.error(axis.span(), format!("sweep.format: {e}")))?;
        let system = System::GridWorld(GridWorldSystem {
            agent: grid.agent.with_format(Some(format)),
            ..grid.clone()
        });
        for mut point in points_of(sweep, stage, guarded, &system, run, room, source)? {
            point.key = format!("{}@{format}", point.key);
            point.format = Some(format);
            point.axes.format = Some(format.to_string());
            points.push(point);
        }
    }
    Ok(points)
}

/// The points of one sweep for `system` as it is (every axis but the format), at most
/// `room` of them.
fn points_of(
    sweep: &Spanned<SweepTable>,
    stage: Stage,
    guarded: bool,
    system: &System,
    run: (Option<u64>, Option<u64>),
    room: usize,
    source: &Source,
) -> Result<Vec<Point>> {
    let table = sweep.get_ref();
    let span = |axis: Option<Range<usize>>| axis.unwrap_or_else(|| sweep.span());
    let bits_words = words(&table.bits, "all");
    let sites = words(&table.site, "*");
    let formats = site_formats(
        &sites,
        stage,
        guarded,
        system,
        span(at(&table.site)),
        source,
    )?;
    // The axes every fault model of the sweep shares, read once (only when one is not none:
    // a fault-free sweep needs no amount).
    let mut shared: Option<(Vec<FaultAmount>, Vec<BitSelector>)> = None;
    let mut points = Vec::new();
    for model_word in table.model.get_ref().to_vec() {
        if model_word == "none" {
            points.push(fault_free());
            continue;
        }
        let model: FaultModel = model_word.parse().map_err(|e| {
            source.error(
                table.model.span(),
                format!("sweep.{e} (or none, for a fault-free point)"),
            )
        })?;
        if shared.is_none() {
            let bits: Vec<BitSelector> = bits_words
                .iter()
                .map(|word| bits(word, &formats, span(at(&table.bits)), source))
                .collect::<Result<_>>()?;
            let amounts = amounts(table, sweep, source)?;
            // Once a sweep: the counts against its sites' bits.
            check_counts(table, &amounts, &bits, &sites, stage, system, source)?;
            shared = Some((amounts, bits));
        }
        let (amounts, bits_list) = shared.as_ref().expect("read above");
        let persistences = persistences(table, model, span(at(&table.mode)), source)?;
        let times = injection_times(table, model, stage, system, source)?;
        let fits = [
            amounts.len(),
            persistences.len(),
            bits_list.len(),
            sites.len(),
            times.len(),
        ]
        .iter()
        .try_fold(1usize, |n, &k| n.checked_mul(k))
        .and_then(|made| made.checked_add(points.len()))
        .is_some_and(|n| n <= room);
        if !fits {
            return Err(source.error(
                sweep.span(),
                format!(
                    "sweep: its axes multiply to more points than the campaign may have ({} in all, navfi_lab::campaign::MAX_POINTS, counting each format, policy and mitigation): give shorter axes, or split the campaign",
                    super::MAX_POINTS
                ),
            ));
        }
        // In axis order: amount, mode, bits, site, time.
        let (persistences, sites, times) = (&persistences, &sites, &times);
        let combinations = amounts.iter().flat_map(|&amount| {
            persistences.iter().flat_map(move |&persistence| {
                bits_list.iter().flat_map(move |bits| {
                    sites.iter().flat_map(move |site| {
                        times
                            .iter()
                            .map(move |&time| (amount, persistence, bits, site, time))
                    })
                })
            })
        });
        for (amount, persistence, bits, site, time) in combinations {
            let fault = fault(model, amount, bits, site, persistence, time)
                .map_err(|e| source.error(span(at(&table.mode)), format!("sweep.mode: {e}")))?;
            if let Some((key, why)) = fault.low_voltage_conflict() {
                let axis = match key {
                    "model" => Some(table.model.span()),
                    "mode" => at(&table.mode),
                    "episode" => at(&table.episode),
                    _ => at(&table.step),
                };
                return Err(source.error(span(axis), format!("sweep.{key}: {why}")));
            }
            FaultSchedule::new(vec![fault.clone()])
                .check_within(run.0, run.1)
                .map_err(|e| {
                    let (key, axis) = match fault.timing() {
                        Timing::AtEpisode(_) => ("episode", at(&table.episode)),
                        _ => ("step", at(&table.step)),
                    };
                    source.error(span(axis), format!("sweep.{key}: {e}"))
                })?;
            points.push(fault_point(fault));
        }
    }
    Ok(points)
}

/// Refuses an exact count larger than the bits a point's sites and bit selector offer (it
/// would fail every trial), naming the count, the pattern and the bits there are. Patterns
/// that reach the learner's memory or the guard's profile, whose sizes the trials decide,
/// are left to the trials' own check.
fn check_counts(
    table: &SweepTable,
    amounts: &[FaultAmount],
    bits_list: &[BitSelector],
    patterns: &[String],
    stage: Stage,
    system: &System,
    source: &Source,
) -> Result<()> {
    let counts: Vec<u64> = amounts
        .iter()
        .filter_map(|a| match a {
            FaultAmount::Count(n) => Some(*n),
            _ => None,
        })
        .collect();
    let Some(&largest) = counts.iter().max() else {
        return Ok(());
    };
    let apart = system.learner_sites(stage);
    let policies = system.site_words();
    for site in patterns {
        let pattern = SitePattern::new(site.clone());
        if asks_for_profile(&pattern) || apart.iter().any(|(name, _)| pattern.names(name)) {
            continue;
        }
        for bits in bits_list {
            for sites in &policies {
                let available: u64 = sites
                    .iter()
                    .filter(|(name, ..)| pattern.matches(name))
                    .map(|(_, format, words)| {
                        let mask = bits.mask(*format).unwrap_or(0);
                        u64::from(mask.count_ones()) * *words as u64
                    })
                    .sum();
                if largest > available {
                    return Err(source.error(
                        at(&table.count).unwrap_or(0..0),
                        format!(
                            "sweep.count = {largest}: site `{site}` with bits `{bits}` offers {available} bits, fewer than the count (each fault strikes a distinct bit): give a count of at most {available}, or more sites"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// An axis given as an empty list would make no points (and a campaign of none): refused,
/// naming it.
fn refuse_empty_axes(table: &SweepTable, source: &Source) -> Result<()> {
    fn empty<T>(axis: &OneOrMany<T>) -> bool {
        matches!(axis, OneOrMany::Many(values) if values.is_empty())
    }
    let axes = [
        (
            "model",
            Some(empty(table.model.get_ref())),
            Some(table.model.span()),
        ),
        (
            "ber",
            table.ber.as_ref().map(|a| empty(a.get_ref())),
            at(&table.ber),
        ),
        (
            "count",
            table.count.as_ref().map(|a| empty(a.get_ref())),
            at(&table.count),
        ),
        (
            "voltage",
            table.voltage.as_ref().map(|a| empty(a.get_ref())),
            at(&table.voltage),
        ),
        (
            "chip",
            table.chip.as_ref().map(|a| empty(a.get_ref())),
            at(&table.chip),
        ),
        (
            "episode",
            table.episode.as_ref().map(|a| empty(a.get_ref())),
            at(&table.episode),
        ),
        (
            "step",
            table.step.as_ref().map(|a| empty(a.get_ref())),
            at(&table.step),
        ),
        (
            "mode",
            table.mode.as_ref().map(|a| empty(a.get_ref())),
            at(&table.mode),
        ),
        (
            "bits",
            table.bits.as_ref().map(|a| empty(a.get_ref())),
            at(&table.bits),
        ),
        (
            "site",
            table.site.as_ref().map(|a| empty(a.get_ref())),
            at(&table.site),
        ),
        (
            "format",
            table.format.as_ref().map(|a| empty(a.get_ref())),
            at(&table.format),
        ),
    ];
    match axes.into_iter().find(|(_, empty, _)| *empty == Some(true)) {
        Some((key, _, span)) => Err(source.error(
            span.unwrap_or(0..0),
            format!("sweep.{key}: an empty list makes no points; give at least one value"),
        )),
        None => Ok(()),
    }
}

/// An axis of words, or `[default]` when the sweep does not give it.
fn words(axis: &Option<Spanned<OneOrMany<String>>>, default: &str) -> Vec<String> {
    axis.as_ref()
        .map_or(vec![default.to_string()], |a| a.get_ref().to_vec())
}

/// The formats of the sites each pattern matches (a pattern matching none is an error). The
/// guard's profile (`guard.<site>`, in the site's format) is a site only for a pattern that
/// names it, and only where a guard runs.
fn site_formats(
    patterns: &[String],
    stage: Stage,
    guarded: bool,
    system: &System,
    span: Range<usize>,
    source: &Source,
) -> Result<Vec<(String, Format)>> {
    let mut sites = system.sites();
    if patterns
        .iter()
        .any(|site| asks_for_profile(&SitePattern::new(site.clone())))
    {
        if stage != Stage::Inference || !guarded {
            return Err(source.error(
                span,
                "sweep.site: the guard's profile (guard.*) is memory only where the range guard runs: stage = \"inference\" with range-guard or range-clip in evaluation.mitigation",
            ));
        }
        let profile: Vec<(String, Format)> = sites
            .iter()
            .map(|(name, format)| (format!("{PROFILE_PREFIX}{name}"), *format))
            .collect();
        // What a pattern strikes of the profile is its `guard.` part alone.
        for site in patterns {
            if let Some(part) = profile_part(&SitePattern::new(site.clone()))
                && !profile.iter().any(|(name, _)| part.matches(name))
            {
                return Err(source.error(
                    span,
                    format!(
                        "sweep.site: `{}` matches none of the guard's profile ({})",
                        part.as_str(),
                        names(&profile)
                    ),
                ));
            }
        }
        sites.extend(profile);
    }
    // The learner's own memory (a DQN's target network and exploration rate, in training):
    // only patterns that name it reach it.
    let apart = system.learner_sites(stage);
    let mut formats = Vec::new();
    for site in patterns {
        let pattern = SitePattern::new(site.clone());
        let matched = formats.len();
        formats.extend(
            sites
                .iter()
                .filter(|(name, _)| pattern.matches(name))
                .chain(apart.iter().filter(|(name, _)| pattern.names(name)))
                .cloned(),
        );
        if formats.len() == matched {
            let mut all = sites.clone();
            all.extend(apart.iter().cloned());
            return Err(source.error(
                span,
                format!(
                    "sweep.site: `{site}` matches no site of this agent ({})",
                    names(&all)
                ),
            ));
        }
    }
    Ok(formats)
}

/// The site names of a list, comma-separated, for errors.
pub(super) fn names(sites: &[(String, Format)]) -> String {
    let names: Vec<&str> = sites.iter().map(|(name, _)| name.as_str()).collect();
    names.join(", ")
}

/// The sweep's amounts: its `ber`s, its `count`s, or its `voltage`s times its chips
/// (exactly one of the three axes).
fn amounts(
    table: &SweepTable,
    sweep: &Spanned<SweepTable>,
    source: &Source,
) -> Result<Vec<FaultAmount>> {
    let given: Vec<(&str, Range<usize>)> = [
        ("ber", at(&table.ber)),
        ("count", at(&table.count)),
        ("voltage", at(&table.voltage)),
    ]
    .into_iter()
    .filter_map(|(key, span)| span.map(|span| (key, span)))
    .collect();
    if let [(first, _), (second, span), ..] = given.as_slice() {
        return Err(source.error(
            span.clone(),
            format!("sweep.{second}: give one of ber, count and voltage, not {first} and {second}"),
        ));
    }
    if table.voltage.is_none()
        && let Some(span) = at(&table.chip).or(at(&table.chips))
    {
        return Err(source.error(
            span,
            "sweep.chip: chips have weak cells at a supply voltage: give voltage = [...] with them",
        ));
    }
    if let Some(ber) = &table.ber {
        return ber
            .get_ref()
            .to_vec()
            .into_iter()
            .map(|p| {
                if p == 0.0 {
                    // Also what a rate too small for a float (1e-400) reads as.
                    return Err(source.error(
                        ber.span(),
                        "sweep.ber: a BER of 0 (or below 1e-308, which reads as 0) injects nothing; use model = \"none\" for a fault-free point",
                    ));
                }
                BitErrorRate::new(p)
                    .map(FaultAmount::Ber)
                    .map_err(|e| source.error(ber.span(), format!("sweep.ber: {e}")))
            })
            .collect();
    }
    if let Some(count) = &table.count {
        return Ok(count
            .get_ref()
            .to_vec()
            .into_iter()
            .map(FaultAmount::Count)
            .collect());
    }
    let Some(voltage) = &table.voltage else {
        return Err(source.error(
            sweep.span(),
            "sweep: give ber = [...], count = [...] or voltage = [...]",
        ));
    };
    let chips = chips(table, source)?;
    let mut amounts = Vec::new();
    for volts in voltage.get_ref().to_vec() {
        for &chip in &chips {
            let map = LowVoltage::new(volts, chip).map_err(|e| {
                source.error(
                    voltage.span(),
                    format!("sweep.voltage: {e} ({})", SRAM_65NM.name),
                )
            })?;
            amounts.push(FaultAmount::LowVoltage(map));
        }
    }
    Ok(amounts)
}

/// The chips of a voltage sweep: its `chip` list, or 1 to `chips`, or (neither given) each
/// repetition its own chip.
fn chips(table: &SweepTable, source: &Source) -> Result<Vec<Chip>> {
    match (&table.chip, &table.chips) {
        (Some(_), Some(count)) => Err(source.error(
            count.span(),
            "sweep.chips: give either chip = [...] (which chips) or chips = N (chips 1 to N), not both",
        )),
        (Some(list), None) => {
            let chips = list.get_ref().to_vec();
            if chips.contains(&0) {
                return Err(source.error(
                    list.span(),
                    "sweep.chip: chips are numbered from 1",
                ));
            }
            Ok(chips.into_iter().map(Chip::Numbered).collect())
        }
        (None, Some(count)) => match *count.get_ref() {
            0 => Err(source.error(
                count.span(),
                "sweep.chips: a chip count of 0 makes no points; give 1 or more (chips 1 to N)",
            )),
            n if n > MAX_CHIPS => Err(source.error(
                count.span(),
                format!("sweep.chips: at most {MAX_CHIPS} chips a sweep"),
            )),
            n => Ok((1..=n).map(Chip::Numbered).collect()),
        },
        (None, None) => Ok(vec![Chip::EachRepetition]),
    }
}

/// The most chips a `chips = N` sweep may name (each is a point per voltage; docs
/// reference/safety.md lists it).
const MAX_CHIPS: u64 = 1000;

/// The sweep's modes, or the model's default (transient-M for a flip, permanent otherwise).
fn persistences(
    table: &SweepTable,
    model: FaultModel,
    span: Range<usize>,
    source: &Source,
) -> Result<Vec<Persistence>> {
    match &table.mode {
        None => Ok(vec![model.default_persistence()]),
        Some(modes) => modes
            .get_ref()
            .to_vec()
            .iter()
            .map(|mode| {
                mode.parse()
                    .map_err(|e| source.error(span.clone(), format!("sweep.{e}")))
            })
            .collect(),
    }
}

/// A bit selector, checked against the format of every site the sweep's patterns match.
fn bits(
    word: &str,
    formats: &[(String, Format)],
    span: Range<usize>,
    source: &Source,
) -> Result<BitSelector> {
    let bits: BitSelector = word
        .parse()
        .map_err(|e| source.error(span.clone(), format!("sweep.{e}")))?;
    for (name, format) in formats {
        bits.mask(*format).map_err(|e| {
            source.error(
                span.clone(),
                format!(
                    "sweep.bits: site `{name}` ({format}): {e}; give a site pattern (sweep.site) that picks only sites whose format has these bits"
                ),
            )
        })?;
    }
    Ok(bits)
}

/// One fault of the sweep; `time` is its injection time where the sweep gives one (else
/// every step for a one-read fault, static otherwise).
fn fault(
    model: FaultModel,
    amount: FaultAmount,
    bits: &BitSelector,
    site: &str,
    persistence: Persistence,
    time: Option<Timing>,
) -> navfi_core::Result<FaultSpec> {
    let timing = match (time, persistence) {
        (Some(time), _) => time,
        (None, Persistence::OneRead) => Timing::EveryStep,
        (None, _) => Timing::Static,
    };
    FaultSpec::new(model, amount)
        .with_bits(bits.clone())
        .with_sites(SitePattern::new(site))
        .with_timing(timing)
        .with_persistence(persistence)
}

/// The point of a fault, its axes the fault's canonical words.
fn fault_point(fault: FaultSpec) -> Point {
    let (ber, count, voltage, chip) = match fault.amount() {
        FaultAmount::Ber(rate) => (Some(rate.value()), None, None, None),
        FaultAmount::Count(n) => (None, Some(n), None, None),
        FaultAmount::LowVoltage(map) => (
            Some(map.rate().value()),
            None,
            Some(map.volts()),
            match map.chip() {
                Chip::Numbered(n) => Some(n),
                Chip::EachRepetition => None,
            },
        ),
    };
    let (episode, step) = match fault.timing() {
        Timing::AtEpisode(k) => (Some(k), None),
        Timing::AtStep(k) => (None, Some(k)),
        _ => (None, None),
    };
    let random_step = fault.timing().random_range_text();
    Point {
        key: fault.to_string(),
        seed_key: fault.to_string(),
        mitigation: Mitigation::None,
        axes: Axes {
            model: fault.model().name().to_string(),
            ber,
            count,
            episode,
            step,
            mode: fault.persistence().name().to_string(),
            bits: fault.bits().to_string(),
            site: fault.sites().as_str().to_string(),
            mitigation: no_mitigation(),
            random_step,
            policy: None,
            format: None,
            voltage,
            chip,
        },
        fault: Some(fault),
        format: None,
        policy: 0,
    }
}

/// The fault-free point.
fn fault_free() -> Point {
    Point {
        key: "none".into(),
        seed_key: "none".into(),
        mitigation: Mitigation::None,
        fault: None,
        axes: Axes {
            model: "none".into(),
            ber: None,
            count: None,
            episode: None,
            step: None,
            mode: "none".into(),
            bits: "all".into(),
            site: "*".into(),
            mitigation: no_mitigation(),
            random_step: None,
            policy: None,
            format: None,
            voltage: None,
            chip: None,
        },
        format: None,
        policy: 0,
    }
}

/// The timings of a `step` axis: numbers, and `"random"` or `"A..B"` (a step each trial
/// draws: drone fine-tuning only, whose length in steps is known).
fn step_times(
    axis: &Spanned<OneOrMany<StepValue>>,
    system: &System,
    source: &Source,
) -> Result<Vec<Timing>> {
    axis.get_ref()
        .to_vec()
        .into_iter()
        .map(|value| {
            let timing = match value {
                StepValue::Number(k) => Timing::AtStep(k),
                StepValue::Text(text) => match Timing::parse_step(&text) {
                    Ok(Timing::EveryStep) | Err(_) => {
                        return Err(source.error(
                            axis.span(),
                            format!(
                                "sweep.step: `{text}` is not a step number, \"random\" or \"A..B\""
                            ),
                        ));
                    }
                    Ok(timing) => timing,
                },
            };
            if matches!(timing, Timing::AtRandomStep { .. }) && !matches!(system, System::Drone(_))
            {
                return Err(source.error(
                    axis.span(),
                    "sweep.step: a random step is drawn over a run of known length, a drone fine-tuning's; Grid World's episodes end when they end: give steps",
                ));
            }
            Ok(timing)
        })
        .collect()
}

/// When a sweep's training flips strike: at each of its `episode`s or `step`s (one of
/// them, for flips in training only); `[None]` (the fault's default timing) otherwise.
fn injection_times(
    table: &SweepTable,
    model: FaultModel,
    stage: Stage,
    system: &System,
    source: &Source,
) -> Result<Vec<Option<Timing>>> {
    let axis = match (&table.episode, &table.step) {
        (Some(_), Some(step)) => {
            return Err(source.error(
                step.span(),
                "sweep.step: give either episode or step, not both",
            ));
        }
        (Some(e), None) => {
            let times = e.get_ref().to_vec().into_iter().map(Timing::AtEpisode);
            Some(("episode", e.span(), times.collect::<Vec<_>>()))
        }
        (None, Some(s)) => Some(("step", s.span(), step_times(s, system, source)?)),
        (None, None) => None,
    };
    match (axis, model, stage) {
        (Some((_, _, times)), FaultModel::BitFlip, Stage::Training) => {
            Ok(times.into_iter().map(Some).collect())
        }
        (Some((name, span, _)), _, Stage::Inference) => Err(source.error(
            span,
            format!("sweep.{name}: inference faults have no injection {name}"),
        )),
        (Some((name, span, _)), _, Stage::Training) => Err(source.error(
            span,
            format!(
                "sweep.{name}: a {model} fault lasts the whole run; give {name}s only for flip"
            ),
        )),
        // Without a time, a training flip strikes before training, as the same words do in
        // `--fault` (one grammar, one meaning).
        (None, _, _) => Ok(vec![None]),
    }
}
