//! Finds the order of a half's or a set's stops that slews least, with each axis turning the
//! way its travel allows.

use crate::plan::Travel;

/// Returns the cost of a move between two poses and the pose it comes to rest at.
///
/// The cost is (time, turns). The time is the longer of the two axes' turns, since they move
/// together, each the way its travel allows; the turns are the two added together.
pub(crate) fn slew(travel: &Travel, a: (f64, f64), b: (f64, f64)) -> ((f64, f64), (f64, f64)) {
    let (phi, beta) = (travel.phi_turn(a.0, b.0), travel.beta_turn(a.1, b.1));
    (
        (phi.angle.max(beta.angle), phi.angle + beta.angle),
        (phi.rest, beta.rest),
    )
}

/// Returns the labels of `stops` (label, pose) in the order that slews least from `from`
/// through all of them and, given `then`, on to that pose, with the axes turning the ways
/// `travel` allows.
///
/// Of tours equally long, the one that turns the axes least wins: an axis left where it is
/// lands again within a short correction's scatter instead of a long slew's. In the I half,
/// for example, I3 after I4 keeps φ where I1 after I4 would not, and the first-order
/// reduction's neglected (Δφ)² term grows with every long φ slew. Of tours equal in both, the
/// first in the order of `stops` wins.
pub(crate) fn shortest_tour<T: Copy>(
    travel: &Travel,
    from: (f64, f64),
    stops: &[(T, (f64, f64))],
    then: Option<(f64, f64)>,
) -> Vec<T> {
    let mut search = Search {
        travel,
        stops,
        then,
        order: Vec::with_capacity(stops.len()),
        used: vec![false; stops.len()],
        best: ((f64::INFINITY, f64::INFINITY), Vec::new()),
    };
    search.extend(from, (0.0, 0.0));
    search.best.1.iter().map(|&k| stops[k].0).collect()
}

/// Costs closer than this count as equal, so that rounding does not decide between tours.
const SAME: f64 = 1e-9;

/// Returns whether cost `a` (time, turns) beats `b`: less time, or the same time and fewer
/// turns.
fn better(a: (f64, f64), b: (f64, f64)) -> bool {
    a.0 < b.0 - SAME || (a.0 < b.0 + SAME && a.1 < b.1 - SAME)
}

/// Searches the tours depth first, in lexicographic order of the stops, and abandons a
/// partial tour as soon as it can no longer beat the best one found (both parts of the cost
/// only grow along a tour). Ten stops (a first set's eight positions and both faces of the
/// mark, in one tour) make 3 628 800 tours; on the simulated station it completes between a
/// few dozen and about 1300 of them.
struct Search<'a, T> {
    travel: &'a Travel,
    stops: &'a [(T, (f64, f64))],
    then: Option<(f64, f64)>,
    order: Vec<usize>,
    used: Vec<bool>,
    best: ((f64, f64), Vec<usize>),
}

impl<T> Search<'_, T> {
    fn extend(&mut self, at: (f64, f64), cost: (f64, f64)) {
        let not_better = |cost: (f64, f64), best: (f64, f64)| {
            cost.0 > best.0 + SAME || (cost.0 > best.0 - SAME && cost.1 > best.1 - SAME)
        };
        if not_better(cost, self.best.0) {
            return;
        }
        if self.order.len() == self.stops.len() {
            let total = match self.then {
                Some(pose) => {
                    let ((time, turns), _) = slew(self.travel, at, pose);
                    (cost.0 + time, cost.1 + turns)
                }
                None => cost,
            };
            if better(total, self.best.0) {
                self.best = (total, self.order.clone());
            }
            return;
        }
        for k in 0..self.stops.len() {
            if self.used[k] {
                continue;
            }
            let ((time, turns), rest) = slew(self.travel, at, self.stops[k].1);
            self.used[k] = true;
            self.order.push(k);
            self.extend(rest, (cost.0 + time, cost.1 + turns));
            self.order.pop();
            self.used[k] = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_model::angles::{ARCMIN, DEG};

    fn deg(phi: f64, beta: f64) -> (f64, f64) {
        (phi * DEG, beta * DEG)
    }

    /// Calls `visit` with every permutation of `items[k..]` (after `items[..k]`), in
    /// lexicographic order of the original positions.
    fn permute(items: &mut [usize], k: usize, visit: &mut impl FnMut(&[usize])) {
        if k == items.len() {
            visit(items);
            return;
        }
        for i in k..items.len() {
            items[k..=i].rotate_right(1);
            permute(items, k + 1, visit);
            items[k..=i].rotate_left(1);
        }
    }

    /// The cost (time, turns) of visiting `stops` in `order` from `from`, then `then`.
    fn tour_cost(
        travel: &Travel,
        from: (f64, f64),
        stops: &[(usize, (f64, f64))],
        order: &[usize],
        then: Option<(f64, f64)>,
    ) -> (f64, f64) {
        let (mut at, mut total) = (from, (0.0, 0.0));
        for pose in order.iter().map(|&k| stops[k].1).chain(then) {
            let ((time, turns), rest) = slew(travel, at, pose);
            (at, total) = (rest, (total.0 + time, total.1 + turns));
        }
        total
    }

    #[test]
    fn the_search_finds_the_first_of_the_cheapest_orders() {
        // All eight positions and the inverted mark of the simulated station, from the
        // upright mark, on to the park: every one of the 362 880 orders against the search.
        let mut stops = i_positions().to_vec();
        stops.extend([
            (0, deg(321.4, 0.0)),
            (1, deg(141.4, 0.0)),
            (2, deg(141.4, 180.0)),
            (3, deg(321.4, 180.0)),
            (8, deg(64.5, 180.0)),
        ]);
        for travel in [Travel::default(), ENDS_AT_ZERO] {
            let (from, then) = (deg(244.5, 0.0), Some(deg(0.0, 90.0)));
            let mut best = ((f64::INFINITY, f64::INFINITY), Vec::new());
            permute(&mut (0..stops.len()).collect::<Vec<_>>(), 0, &mut |order| {
                let cost = tour_cost(&travel, from, &stops, order, then);
                if better(cost, best.0) {
                    best = (cost, order.iter().map(|&k| stops[k].0).collect());
                }
            });
            assert_eq!(shortest_tour(&travel, from, &stops, then), best.1);
        }
    }

    #[test]
    fn permute_visits_every_order_once() {
        let mut seen = Vec::new();
        permute(&mut [0, 1, 2, 3], 0, &mut |o| seen.push(o.to_vec()));
        assert_eq!(seen.len(), 24);
        assert_eq!(seen[0], [0, 1, 2, 3]);
        assert_eq!(seen[23], [3, 2, 1, 0]);
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), 24);
    }

    #[test]
    fn the_d_half_goes_from_the_upright_mark_to_the_inverted_one_the_short_way() {
        // Raw circle of the simulated station: mark at 244.5° upright, 64.5° inverted; D1..D4
        // at 321.4°/141.4° in the two faces.
        let d = [
            (0, deg(321.4, 0.0)),
            (1, deg(141.4, 0.0)),
            (2, deg(141.4, 180.0)),
            (3, deg(321.4, 180.0)),
        ];
        let tour = |travel| shortest_tour(&travel, deg(244.5, 0.0), &d, Some(deg(64.5, 180.0)));
        // 77° to D1, 180° to D2, 180° to D4 (both axes at once), 180° to D3, 77° to the mark:
        // 694° against 77° + 3 × 180° + 103° = 720° in D1..D4 order.
        assert_eq!(tour(Travel::default()), [0, 1, 3, 2]);
        // Travel ending at the circles' zeros crosses no end on that tour.
        assert_eq!(tour(ENDS_AT_ZERO), [0, 1, 3, 2]);
    }

    #[test]
    fn the_i_half_starts_next_to_the_inverted_mark_and_keeps_phi_in_pairs() {
        let i = i_positions();
        let free = Travel::default();
        let order = shortest_tour(&free, deg(64.5, 180.0), &i, None);
        // I4, I3, I1, I2 and I4, I1, I2, I3 both take 33° + 3 × 180°; the first turns φ
        // twice, not three times.
        assert_eq!(order, [7, 6, 4, 5]);
        assert!((tour_time(&free, &i, &order) / DEG - (33.0 + 3.0 * 180.0)).abs() < 1e-9);
    }

    #[test]
    fn one_tour_of_the_simulated_station_moves_phi_a_quarter_turn_at_a_time() {
        // D1..D4 (0..3), I1..I4 (4..7) and the inverted mark (8) from the upright mark, on to
        // the station's park (β up in the upright mark's azimuth); travel ends at the zeros.
        let mut stops = vec![
            (0, deg(321.4, 0.0)),
            (1, deg(141.4, 0.0)),
            (2, deg(141.4, 180.0)),
            (3, deg(321.4, 180.0)),
        ];
        stops.extend(i_positions());
        stops.push((8, deg(64.5, 180.0)));
        let (from, park) = (deg(244.5, 0.0), deg(244.5, 90.0));
        let order = shortest_tour(&ENDS_AT_ZERO, from, &stops, Some(park));
        // I1, D1, D3, I4, the inverted mark, I3, D2, I2, D4: φ turns 90° or less at every
        // move but the face change (D1 to D3, both axes 180° at once) and the slew on to
        // the park; the two halves take six 180° moves.
        assert_eq!(order, [4, 0, 2, 7, 8, 6, 1, 5, 3]);
        let halves = [0, 1, 3, 2, 8, 7, 6, 5, 4];
        // Each stop's label is its index in `stops`.
        let cost =
            |order: &[usize]| tour_cost(&ENDS_AT_ZERO, from, &stops, order, Some(park)).0 / DEG;
        let (one, two) = (cost(&order), cost(&halves));
        assert!(one < 0.8 * two, "one tour {one:.1}°, halves {two:.1}°");
    }

    /// The I positions (index, raw circle) of the simulated station.
    fn i_positions() -> [(usize, (f64, f64)); 4] {
        [
            (4, deg(231.5, 33.0)),
            (5, deg(231.5, 213.0)),
            (6, deg(51.5, 327.0)),
            (7, deg(51.5, 147.0)),
        ]
    }

    /// Travel that ends at both circles' zeros, as the simulated controllers' does.
    const ENDS_AT_ZERO: Travel = Travel {
        phi_end: Some(0.0),
        beta_end: Some(0.0),
        end_zone: 10.0 * ARCMIN,
    };

    /// Slew time (as an angle) from the inverted mark through the I positions `i` in `order`.
    fn tour_time(travel: &Travel, i: &[(usize, (f64, f64))], order: &[usize]) -> f64 {
        let indices: Vec<usize> = order.iter().map(|k| k - 4).collect();
        tour_cost(travel, deg(64.5, 180.0), i, &indices, None).0
    }

    #[test]
    fn a_tour_does_not_cross_the_end_of_an_axis_travel() {
        let i = i_positions();
        // I3 (β 327°) to I1 (β 33°) is 66° on a free circle but 294° back through 180° when
        // β's travel ends at 0°: I4, I3, I2, I1 keeps every move at 180°.
        let order = shortest_tour(&ENDS_AT_ZERO, deg(64.5, 180.0), &i, None);
        assert_eq!(order, [7, 6, 5, 4]);
        assert!((tour_time(&ENDS_AT_ZERO, &i, &order) / DEG - (33.0 + 3.0 * 180.0)).abs() < 1e-9);
        let free_order = [7, 6, 4, 5];
        let crossing = tour_time(&ENDS_AT_ZERO, &i, &free_order) / DEG;
        assert!(
            (crossing - (33.0 + 180.0 + 294.0 + 180.0)).abs() < 1e-9,
            "{crossing}"
        );
        // From the D half's last position in φ 321° (a later set), the inverted face is
        // 90° away on a free circle and 270° away back through φ's end at 0°.
        let travel = ENDS_AT_ZERO;
        assert!((travel.phi_turn(321.0 * DEG, 51.0 * DEG).angle / DEG - 270.0).abs() < 1e-9);
        assert!(
            (Travel::default().phi_turn(321.0 * DEG, 51.0 * DEG).angle / DEG - 90.0).abs() < 1e-9
        );
    }

    #[test]
    fn a_target_within_the_end_zone_is_reached_from_the_side_the_axis_is_on() {
        let travel = Travel {
            beta_end: Some(1.0 * ARCMIN),
            ..ENDS_AT_ZERO
        };
        // β = 0 lies 1′ beyond the end seen from the park at 90°: the axis stops at the end,
        // 89° 59′ away, not 270° round; from 270° it is on this side, 90° the other way.
        let from_park = travel.beta_turn(90.0 * DEG, 0.0).angle;
        assert!(
            (from_park - 90.0 * DEG + ARCMIN).abs() < 1e-9,
            "{from_park}"
        );
        assert!((travel.beta_turn(270.0 * DEG, 0.0).angle - 90.0 * DEG).abs() < 1e-9);
        // A set's D1 at β = 0 after I1 at 33°: 33° down, not 327° up.
        assert!(travel.beta_turn(33.0 * DEG, 0.0).angle < 33.0 * DEG);
        // The axis stopped at the end is on its lower side: 33° is 33° up from there. Where
        // it reached β = 0 from above, 0 is inside the travel and 33° is the long way round.
        let rest = travel.beta_turn(90.0 * DEG, 0.0).rest;
        assert!((travel.beta_turn(rest, 33.0 * DEG).angle - 33.0 * DEG + ARCMIN).abs() < 1e-9);
        let rest = travel.beta_turn(270.0 * DEG, 0.0).rest;
        assert!((travel.beta_turn(rest, 33.0 * DEG).angle - 327.0 * DEG).abs() < 1e-9);
        // The upper side of the end: 20′ below 0 is reached from 90° the long way round;
        // 6′ is 5′ beyond the end from there, so the axis stops on the end's upper side, and
        // 10° is the long way round again.
        let rest = travel.beta_turn(90.0 * DEG, -20.0 * ARCMIN).rest;
        let upper = travel.beta_turn(rest, 6.0 * ARCMIN);
        assert!((upper.angle - 21.0 * ARCMIN).abs() < 1e-9, "{upper:?}");
        let on = travel.beta_turn(upper.rest, 10.0 * DEG).angle;
        assert!((on - 350.0 * DEG - ARCMIN).abs() < 1e-9, "{on}");
        // Farther beyond than the zone the axis goes the long way round.
        let far = travel.beta_turn(90.0 * DEG, -20.0 * ARCMIN).angle;
        assert!((far - 270.0 * DEG + 20.0 * ARCMIN).abs() < 1e-9, "{far}");
    }
}
