//! The drone report's pictures: for each fault location, one trial's flights seen from
//! above beside its fault-free twin's. A store keeps metrics, not paths, so the trial is
//! flown again from its seed (a trial is a pure function of it): the report needs the
//! campaign, with its policy, beside the store.

use super::{escape, series_name, write_file};
use crate::campaign::{Campaign, Mitigation, Point, System};
use crate::error::{Error, Result};
use crate::experiment::{Experiment, TracedFlights};
use crate::record::TrialRecord;
use crate::top_view::{COLLISION, FAULT_FREE, FAULT_FREE_COLLISION, FAULTY, TopView};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The repetition every picture re-flies.
const REPETITION: u64 = 0;

/// A picture of a report: its title, PNG file name and caption.
pub(super) struct Picture {
    pub title: String,
    pub png: String,
    pub caption: String,
}

/// For a drone campaign, one picture a fault location (model, mode, bits and site, at any
/// BER, step or mitigation), of its point with the most faults (the largest BER or count;
/// the first such point in campaign order), unmitigated where such a point exists:
/// repetition 0 re-flown beside its twin.
/// Empty for Grid World. `records` are the store's, to check the re-flown distance against.
pub(super) fn flight_pictures(
    campaign: &Campaign,
    records: &[TrialRecord],
    directory: &Path,
) -> Result<Vec<Picture>> {
    let System::Drone(system) = &campaign.system else {
        return Ok(Vec::new());
    };
    let mut locations: BTreeMap<String, &Point> = BTreeMap::new();
    for point in campaign.points.iter().filter(|p| p.fault.is_some()) {
        // A location is where and how faults strike, at any BER, step or mitigation.
        let location = series_name(&crate::campaign::Axes {
            mitigation: "none".into(),
            step: None,
            ..point.axes.clone()
        });
        let better = |held: &Point| {
            let rank = |p: &Point| {
                (
                    p.mitigation == Mitigation::None,
                    p.axes.ber.unwrap_or(0.0),
                    p.axes.count.unwrap_or(0),
                )
            };
            rank(point).partial_cmp(&rank(held)) == Some(std::cmp::Ordering::Greater)
        };
        match locations.get(&location) {
            Some(held) if !better(held) => {}
            _ => {
                locations.insert(location, point);
            }
        }
    }
    let experiment = Experiment::new(campaign);
    let mut pictures = Vec::new();
    for (k, (location, point)) in locations.iter().enumerate() {
        let traced = experiment
            .trace(point, REPETITION)?
            .expect("a drone campaign's trials trace");
        let mut view = TopView::of(&system.map, 0.5);
        draw(
            &mut view,
            &traced.fault_free,
            5.0,
            FAULT_FREE,
            FAULT_FREE_COLLISION,
        );
        draw(&mut view, &traced.faulty, 2.0, FAULTY, COLLISION);
        view.draw_spawns(&system.map.spawns);
        let png = format!("flights-{k}.png");
        write_file(&directory.join(&png), &view.png())?;
        let stored = records
            .iter()
            .find(|r| r.point == point.key && r.repetition == REPETITION)
            .and_then(|r| r.metrics.distance);
        let faulty = mean_distance(&traced.faulty);
        let check = match stored {
            Some(d) if d == faulty => " (the stored trial's, as it must be)".to_string(),
            Some(d) => format!(
                " (the store holds {d:?} m for this trial, re-flown {faulty:?}: it was made by another navfi or CPU)"
            ),
            None => " (the store holds no such trial yet)".to_string(),
        };
        let mut caption = String::new();
        write!(
            caption,
            "Point {}, repetition {REPETITION} (seed {}), flown again from its seed: the faulty flights (red, narrow) flew {faulty:.2} m on average{check}, {} of {} ending in a collision (black X); its fault-free twin (blue, wide: the same seed, spawns and action noise without faults) {:.2} m, {} of {} colliding (navy X). The paths coincide until a fault changes an action. Green: the map's spawns; slice at 0.5 m (walls dark, blocks blue-grey, clutter brown).",
            point.key,
            experiment.seed(point, REPETITION).value(),
            collided(&traced.faulty),
            traced.faulty.flights.len(),
            mean_distance(&traced.fault_free),
            collided(&traced.fault_free),
            traced.fault_free.flights.len(),
        )
        .ok();
        pictures.push(Picture {
            title: format!("Flights from above: {location}"),
            png,
            caption,
        });
    }
    Ok(pictures)
}

/// Draws every flight of `flown`, marking collisions in `mark`.
fn draw(view: &mut TopView, flown: &TracedFlights, width: f32, colour: [u8; 3], mark: [u8; 3]) {
    view.draw_flights(&flown.paths, &flown.flights, width, colour, mark);
}

/// The trial's metric: the mean distance of its flights, as `f64` the way records hold it.
fn mean_distance(flown: &TracedFlights) -> f64 {
    flown.flights.iter().map(|f| f.distance as f64).sum::<f64>() / flown.flights.len() as f64
}

fn collided(flown: &TracedFlights) -> usize {
    flown.flights.iter().filter(|f| f.collided).count()
}

/// The pictures' section of the page.
pub(super) fn section(pictures: &[Picture], html: &mut String) {
    if pictures.is_empty() {
        return;
    }
    html.push_str("<h2>Flights from above</h2>\n");
    for p in pictures {
        writeln!(
            html,
            "<figure><h3>{}</h3><img src=\"{}\" alt=\"{}\" width=\"760\"><figcaption>{}</figcaption></figure>",
            escape(&p.title),
            p.png,
            escape(&p.title),
            escape(&p.caption)
        )
        .ok();
    }
}

/// [`Error::Usage`] unless `campaign` is the store's (the same digest).
pub(super) fn check_campaign(campaign: &Campaign, stored_digest: &str) -> Result<()> {
    if campaign.digest() == stored_digest {
        return Ok(());
    }
    Err(Error::Usage(format!(
        "--campaign: campaign `{}` (digest {}) is not the store's (digest {stored_digest}): give the campaign file the store was run from",
        campaign.name,
        campaign.digest()
    )))
}
