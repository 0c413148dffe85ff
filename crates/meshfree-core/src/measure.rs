//! Measurements on a particle state that do not depend on the method.

use crate::real::{Real, Vector};
use crate::traits::{NeighbourSearch, PointQuery};

/// Surge-front position along `axis`: the largest coordinate of a fluid particle that still has
/// at least one fluid neighbour within the search radius, so that isolated spray does not count
/// (the definition used for the Koshizuka & Oka and Martin & Moyce comparisons). `None` when no
/// particle has a neighbour.
///
/// `fluid_positions` are the fluid particles alone, and `search` must have been updated for
/// them (as a solver's fluid neighbour search is). [`surge_front`] with every particle fluid.
pub fn front_position<T: Real, const D: usize, N: NeighbourSearch<T, D>>(
    fluid_positions: &[Vector<T, D>],
    search: &N,
    axis: usize,
) -> Option<T> {
    surge_front(search, fluid_positions, |_| true, axis, true)
}

/// Surge-front position along `axis` over a mixed particle set: the largest coordinate
/// (`upper`; the smallest otherwise) of a particle with `is_fluid(b)` that has another fluid
/// particle within the query's radius, so that isolated spray and solids do not count.
/// `positions` are those the query was built for. `None` when no fluid particle has a fluid
/// neighbour.
pub fn surge_front<T: Real, const D: usize, Q>(
    query: &Q,
    positions: &[Vector<T, D>],
    is_fluid: impl Fn(usize) -> bool,
    axis: usize,
    upper: bool,
) -> Option<T>
where
    Q: PointQuery<T, D> + ?Sized,
{
    surge_front_noting_unconnected(query, positions, is_fluid, axis, upper, |_| {})
}

/// [`surge_front`], calling `unconnected(i)` for each fluid particle it found without a fluid
/// neighbour while farther than the front found so far: every such particle farther than the
/// returned front is among them (in a decomposed run, the particles whose neighbours may lie on
/// another rank).
pub fn surge_front_noting_unconnected<T: Real, const D: usize, Q>(
    query: &Q,
    positions: &[Vector<T, D>],
    is_fluid: impl Fn(usize) -> bool,
    axis: usize,
    upper: bool,
    mut unconnected: impl FnMut(usize),
) -> Option<T>
where
    Q: PointQuery<T, D> + ?Sized,
{
    let sign = if upper { T::one() } else { -T::one() };
    let mut front: Option<T> = None;
    for (i, x) in positions.iter().enumerate() {
        let reach = sign * x[axis];
        if !is_fluid(i) || front.is_some_and(|f| reach <= f) {
            continue;
        }
        let mut connected = false;
        query.visit_near_point(positions, x, &mut |nb| {
            connected |= nb.index != i && is_fluid(nb.index);
        });
        if connected {
            front = Some(reach);
        } else {
            unconnected(i);
        }
    }
    front.map(|f| sign * f)
}
