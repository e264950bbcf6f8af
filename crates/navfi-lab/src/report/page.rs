//! The report's HTML page and its settings table.

use super::*;
use crate::campaign::Seeding;
use navfi_nn::guard::GuardComparison;

/// The settings table: each system's own settings, with units, as plain text (the page
/// escapes them; `settings.csv` has them as they are).
pub(super) fn settings_rows(
    campaign: &StoredCampaign,
    store: &Store,
    trials: usize,
) -> Result<Vec<(&'static str, String)>> {
    let name = campaign.name.as_str();
    // The row says "per point": a fixed count alone, else the rule.
    let repetitions = match campaign.repetitions {
        Repetitions::Fixed(n) => n.to_string(),
        rule => rule.to_string(),
    };
    let evaluation = &campaign.evaluation;
    let stage = match evaluation.stage {
        Stage::Training => "training (faults while the policy learns)",
        Stage::Inference => "inference (faults while the trained policy acts)",
    };
    let mut rows: Vec<(&'static str, String)> = vec![
        ("campaign", name.to_string()),
        ("description", campaign.description.clone()),
    ];
    // Each system's own settings, with units.
    match &campaign.system {
        StoredSystem::GridWorld { map, agent, .. } => {
            let epsilon = agent.epsilon();
            rows.extend([
                ("environment", format!("Grid World, map {map}")),
                ("agent", agent.name().to_string()),
                ("stage", stage.to_string()),
            ]);
            // A user's own network is evaluated only: no training rows.
            if let Some((learning_rate, discount)) = agent.learning_rate_and_discount() {
                rows.extend([
                    (
                        "training episodes",
                        format!(
                            "{} (+{} extra)",
                            agent.episodes(),
                            evaluation.extra_episodes
                        ),
                    ),
                    (
                        "learning rate, discount",
                        format!("{learning_rate}, {discount}"),
                    ),
                    (
                        "epsilon",
                        format!(
                            "{} to {} over {} episodes (probability of a random action)",
                            epsilon.start, epsilon.end, epsilon.decay_episodes
                        ),
                    ),
                ]);
            }
            rows.push(("policy storage", campaign.system.storage()));
            if evaluation
                .mitigations
                .contains(&crate::campaign::Mitigation::AdaptiveExploration)
            {
                let a = agent.adaptive_settings(&evaluation.adaptive);
                rows.push((
                    "adaptive exploration",
                    format!(
                        "x = {}% (drop of a block's mean reward from {}, of the maximum {}), \
                         y = {} episodes a block, alpha = {}, T = {} episodes; permanent below {}% \
                         of the maximum over the last y {}, y episodes into the steady state{}",
                        a.drop_fraction * 100.0,
                        match a.reference_blocks {
                            0 => "the mean of every block since the last detection".to_string(),
                            1 => "the block before".to_string(),
                            k => format!(
                                "the mean of up to {k} blocks before since the last detection"
                            ),
                        },
                        a.max_reward,
                        a.window,
                        a.alpha,
                        a.steady_episodes,
                        a.permanent_fraction * 100.0,
                        match a.permanent_reward {
                            navfi_rl::PermanentReward::Training => "training episodes",
                            navfi_rl::PermanentReward::Greedy => {
                                "greedy rollouts (one after each training episode)"
                            }
                        },
                        match a.permanent_steady_episodes {
                            Some(t) => format!(
                                " (the constant rate and {t} episodes: T of the permanent test)"
                            ),
                            None => String::new(),
                        }
                    ),
                ));
            }
            if evaluation.stage == Stage::Inference {
                rows.push(("rollouts a trial", evaluation.rollouts.to_string()));
            }
        }
        StoredSystem::Gymnasium(gym) => {
            rows.extend([
                (
                    "environment",
                    format!(
                        "Gymnasium {}{}{}",
                        gym.id,
                        gym.module
                            .as_ref()
                            .map_or(String::new(), |m| format!(" (module {m})")),
                        if gym.wrappers.is_empty() {
                            String::new()
                        } else {
                            format!(", wrapped in {}", gym.wrappers.join(", "))
                        }
                    ),
                ),
                ("agent", "an ONNX model (evaluated, not trained)".to_string()),
                ("stage", stage.to_string()),
                ("policy storage", campaign.system.storage()),
                (
                    "episodes a trial",
                    format!(
                        "{}, each reset with its own seed (the same episodes for every point of a repetition), at most {} steps",
                        gym.episodes, gym.step_cap
                    ),
                ),
                ("success", gym.success.to_string()),
            ]);
            if !gym.metrics.is_empty() {
                rows.push((
                    "info metrics",
                    gym.metrics
                        .iter()
                        .map(|k| format!("info:{k}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                ));
            }
        }
        StoredSystem::Drone(drone) => {
            rows.extend([
                ("environment", format!("drone, map {}", drone.map)),
                (
                    "agent",
                    if drone.onnx {
                        "an ONNX model (flown, not trained by navfi)".to_string()
                    } else {
                        "c3f2 (Double DQN)".to_string()
                    },
                ),
                ("stage", stage.to_string()),
                (
                    if drone.compared.is_empty() {
                        "policy"
                    } else {
                        "policies (an axis: every point on each)"
                    },
                    std::iter::once((&drone.policy, &drone.policy_checksum, &drone.training))
                        .chain(
                            drone
                                .compared
                                .iter()
                                .map(|c| (&c.policy, &c.policy_checksum, &c.training)),
                        )
                        // One policy: its formats have their own row, as before the axis.
                        .map(
                            |(path, checksum, training)| match drone.compared.is_empty() {
                                true => format!("{path} (fnv1a64 {checksum})"),
                                false => format!(
                                    "{path} (fnv1a64 {checksum}; weights {}, activations {})",
                                    training.weight_format, training.activation_format
                                ),
                            },
                        )
                        .collect::<Vec<_>>()
                        .join("; "),
                ),
                (
                    "formats",
                    format!(
                        "weights {}, activations {}",
                        drone.training.weight_format, drone.training.activation_format
                    ),
                ),
                ("flights a trial", evaluation.rollouts.to_string()),
                ("flight step cap", format!("{} steps", drone.cap)),
            ]);
            if let Some(fine_tuning) = drone.fine_tuning {
                rows.push((
                    "fine-tuning a trial",
                    format!(
                        "{} iterations (warm-up {}, ramp end {}){}",
                        fine_tuning.iterations,
                        fine_tuning.warmup,
                        fine_tuning.ramp_end,
                        fine_tuning.replay_storage()
                    ),
                ));
            }
            rows.push(("policy storage", campaign.system.storage()));
        }
    }
    if evaluation
        .mitigations
        .iter()
        .any(crate::campaign::Mitigation::is_range_guard)
    {
        rows.push((
            "range guard compares",
            match evaluation.guard_compares {
                GuardComparison::IntegerBits => "the sign and integer bits of a fixed-point value (the paper's), the whole value of a float, against the fault-free profile widened by 1.1",
                GuardComparison::WholeValue => "the whole value (every bit; the paper's guard compares a fixed-point value's sign and integer bits only), against the fault-free profile widened by 1.1",
            }
            .to_string(),
        ));
    }
    // A code alone and under the guard cost the same bits: listed once.
    let mut codes = Vec::new();
    for code in evaluation.mitigations.iter().filter_map(|m| m.code()) {
        if !codes.contains(&code) {
            codes.push(code);
        }
    }
    if !codes.is_empty() {
        rows.push((
            "redundancy codes (cost)",
            code_costs(&codes, &campaign.system),
        ));
        if let Some(pattern) = &campaign.evaluation.code_sites {
            rows.push((
                "code coverage",
                format!(
                    "the sites `{pattern}` matches; the policy's other sites are plain memory, struck as the none arm's (the cost above is on the covered words alone)"
                ),
            ));
        }
    }
    if campaign.points.iter().any(|p| p.axes.voltage.is_some()) {
        let model = navfi_core::SRAM_65NM;
        rows.extend([
            (
                "voltage model",
                format!(
                    "{}, {} to {} V: {}; a chip's weak cells are stuck at the point's model, the same cells every run, a lower voltage's map holding a higher one's",
                    model.name, model.lowest, model.nominal, model.source
                ),
            ),
            (
                "energy model",
                format!(
                    "processing energy relative to nominal = (V / {} V)^2: dynamic energy at a fixed frequency; leakage and flight energy are left out",
                    model.nominal
                ),
            ),
        ]);
    }
    rows.extend([
        ("seed", campaign.seed.to_string()),
        (
            "seeding",
            match campaign.seeding {
                Seeding::PerPoint => "per point: each point's trials on their own seeds (mitigations of one fault share them)".to_string(),
                Seeding::Paired => "paired: repetition r of every point on one seed, the fault-free point's (common random numbers)".to_string(),
            },
        ),
        ("repetitions per point", repetitions),
    ]);
    if campaign.evaluation.trained_policies > 1 {
        let n = campaign.evaluation.trained_policies;
        rows.push((
            "trained policies",
            format!(
                "{n}: repetition r evaluates the fault-free policy trained from seed {} at point \"policy\", repetition r mod {n} (intervals cover training seeds and faults)",
                campaign.seed
            ),
        ));
    }
    rows.extend([
        ("trials in store", trials.to_string()),
        (
            "confidence",
            format!("{CONFIDENCE} (Wilson intervals for rates, BCa bootstrap for Mean Safe Flight, Student t for other means and paired differences)"),
        ),
        ("campaign digest", store.meta("campaign_digest")?),
        ("navfi version", store.meta("navfi_version")?),
    ]);
    Ok(rows)
}

/// Each code's memory overhead on the policy's word formats and what it adds to a write and
/// a read: the cost column a reader weighs the codes' coverage against.
pub(super) fn code_costs(codes: &[navfi_core::Protection], system: &StoredSystem) -> String {
    let formats = system.word_formats();
    codes
        .iter()
        .map(|code| {
            let memory = formats
                .iter()
                .map(|format| {
                    let overhead = code.overhead(format.bits());
                    format!(
                        "{:.2}% more memory on {format} words ({} extra bit{} a {})",
                        100.0 * overhead.fraction(),
                        overhead.extra_bits,
                        if overhead.extra_bits == 1 { "" } else { "s" },
                        match overhead.data_bits {
                            64 => "64-bit group".to_string(),
                            bits => format!("{bits}-bit word"),
                        }
                    )
                })
                .collect::<Vec<_>>()
                .join(", ");
            let (write, read) = code.operations();
            format!(
                "{}: {memory}; a write adds {write}, a read {read}",
                code.name()
            )
        })
        .chain(std::iter::once(
            "decode times: benches/README.md (cargo bench -p navfi-bench --bench protection); \
             for code points, faults / trial counts the bits reads see changed after decoding"
                .to_string(),
        ))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The page; `sections` are the sites side by side and the outcome classes (each empty
/// where the campaign has none).
#[allow(clippy::too_many_arguments)]
pub(super) fn page(
    campaign: &StoredCampaign,
    drone: bool,
    rows: &[(&str, String)],
    summaries: &[PointSummary],
    comparisons: &[PairedComparison],
    figures: &[Figure],
    pictures: &[flights::Picture],
    sections: &str,
) -> Result<String> {
    let name = campaign.name.as_str();
    let mut html = String::new();
    write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>navfi report: {title}</title>\n<style>\
         body{{font-family:sans-serif;margin:2em auto;max-width:1100px;color:#222}}\
         table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:left;font-size:14px}}\
         th{{background:#f3f3f3}}figure{{margin:2em 0}}figcaption{{font-size:14px;color:#444;max-width:760px}}img{{border:1px solid #ddd}}\
         </style></head><body>\n<h1>navfi report: {title}</h1>\n",
        title = escape(name)
    )
    .ok();
    let findings = largest_effects(summaries, drone);
    if !findings.is_empty() {
        html.push_str("<h2>Largest effects</h2>\n<ul>\n");
        for finding in findings {
            writeln!(html, "<li>{}</li>", escape(&finding)).ok();
        }
        html.push_str("</ul>\n");
    }
    html.push_str("<h2>Settings</h2>\n<table>\n");
    for (key, value) in rows {
        writeln!(html, "<tr><th>{key}</th><td>{}</td></tr>", escape(value)).ok();
    }
    html.push_str("</table>\n<h2>Figures</h2>\n");
    if figures.is_empty() {
        html.push_str(if summaries.iter().all(|s| s.trials == 0) {
            "<p>No figure: the store holds no trials yet (run the campaign into it).</p>\n"
        } else {
            "<p>No figure: the points have no BER or episode axis to plot against.</p>\n"
        });
    }
    for f in figures {
        writeln!(
            html,
            "<figure><h3>{}</h3><img src=\"{}\" alt=\"{}\"><figcaption>{} <a href=\"{}\">Data (CSV)</a>, <a href=\"{}\">PNG (300 dpi)</a></figcaption></figure>",
            escape(&f.title), f.svg, escape(&f.title), escape(&f.caption), f.csv, f.svg.replace(".svg", ".png")
        )
        .ok();
    }
    flights::section(pictures, &mut html);
    // Only the columns that apply: a column some point has a value in.
    type Cell<'a> = (&'a str, Box<dyn Fn(&PointSummary) -> Option<String>>);
    let mut info_keys: Vec<&String> = summaries.iter().flat_map(|s| s.info.keys()).collect();
    info_keys.sort();
    info_keys.dedup();
    let info_titles: Vec<String> = info_keys
        .iter()
        .map(|key| format!("info:{key} / episode [95%]"))
        .collect();
    let mut columns: Vec<Cell> = vec![
        (
            "trials",
            Box::new(|s: &PointSummary| Some(s.trials.to_string())),
        ),
        (
            if drone {
                "flights capped, all of a trial [95%]"
            } else {
                "success rate [95%]"
            },
            Box::new(|s: &PointSummary| Some(interval_cell(Some(s.success), 3))),
        ),
        (
            "Mean Safe Flight, m [95%]",
            Box::new(|s: &PointSummary| s.mean_distance.map(|i| interval_cell(Some(i), 2))),
        ),
        (
            "mean return / episode [95%, bootstrap]",
            Box::new(|s: &PointSummary| s.mean_return.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "mean reward / episode [95%]",
            Box::new(|s: &PointSummary| s.mean_reward.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "converged [95%]",
            Box::new(|s: &PointSummary| s.converged.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "episodes to converge [95%]",
            Box::new(|s: &PointSummary| s.episodes_to_converge.map(|i| interval_cell(Some(i), 1))),
        ),
        (
            "steady [95%]",
            Box::new(|s: &PointSummary| s.steady.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "episodes to steady [95%]",
            Box::new(|s: &PointSummary| s.episodes_to_steady.map(|i| interval_cell(Some(i), 1))),
        ),
        (
            "adaptive exploration's detections / trial [95%]",
            Box::new(|s: &PointSummary| s.detections.map(|i| interval_cell(Some(i), 3))),
        ),
        (
            "faults / trial",
            Box::new(|s: &PointSummary| Some(format!("{:.1}", s.faults_applied.estimate))),
        ),
        (
            "faults making NaN/inf words: trials with any, faults (sites)",
            Box::new(|s: &PointSummary| {
                s.non_finite.as_ref().map(|n| {
                    let sites: Vec<String> = n
                        .sites
                        .iter()
                        .map(|(site, count)| format!("{} {count}", escape(site)))
                        .collect();
                    format!(
                        "{} of {}, {} ({})",
                        n.trials,
                        s.trials,
                        n.faults,
                        sites.join(", ")
                    )
                })
            }),
        ),
    ];
    for (key, title) in info_keys.into_iter().zip(&info_titles) {
        let key = key.clone();
        columns.push((
            title.as_str(),
            Box::new(move |s: &PointSummary| s.info.get(&key).map(|i| interval_cell(Some(*i), 3))),
        ));
    }
    let shown: Vec<&Cell> = columns
        .iter()
        .filter(|(_, cell)| summaries.iter().any(|s| cell(s).is_some()))
        .collect();
    html.push_str("<h2>Points</h2>\n<table>\n<tr><th>point</th>");
    for (title, _) in &shown {
        write!(html, "<th>{title}</th>").ok();
    }
    html.push_str("</tr>\n");
    for s in summaries {
        write!(html, "<tr><td><code>{}</code></td>", escape(&s.key)).ok();
        for (_, cell) in &shown {
            let value = cell(s).unwrap_or_else(|| "&ndash;".into());
            write!(html, "<td>{value}</td>").ok();
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");
    html.push_str(sections);
    if !comparisons.is_empty() {
        html.push_str("<h2>Mitigation against none, paired on seeds</h2>\n<table>\n<tr><th>mitigated point</th><th>pairs</th><th>only baseline succeeded</th><th>only mitigated succeeded</th><th>success difference [95%]</th><th>McNemar p</th><th>mean reward difference [95%]</th><th>MSF difference, m [95%]</th></tr>\n");
        for c in comparisons {
            writeln!(
                html,
                "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                escape(&c.mitigated),
                c.pairs,
                c.only_baseline,
                c.only_mitigated,
                interval_cell(Some(c.success_difference), 3),
                crate::stats::p_value_text(c.mcnemar_p),
                interval_cell(c.reward_difference, 3),
                interval_cell(c.distance_difference, 2)
            )
            .ok();
        }
        html.push_str("</table>\n");
    }
    html.push_str("<p>Every number above is measured from the trials in the store; rerun with the same campaign file to reproduce it.</p>\n</body></html>\n");
    Ok(html)
}
