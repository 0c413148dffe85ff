//! The cell list must find exactly the pairs that brute force finds (same pair sets, same
//! offsets), in 2D and 3D, in f32 and f64, including the degenerate layouts where binning
//! errors would show: empty and single-particle sets, everything in one cell, particles exactly
//! on cell faces and on the grid bounds, and a radius equal to the cell size.

use meshfree_core::{
    NeighbourError, NeighbourSearch, PairSchedule, Permutation, PointQuery, Real, Vector,
    FORWARD_BATCH,
};
use meshfree_neighbours::{BruteForce, CellList};
use rand::{rngs::StdRng, Rng, SeedableRng};
use std::collections::BTreeMap;

/// Pairs (i, j) in input indices with the offset x_i − x_j, found by a search after its update.
fn pairs<T: Real, const D: usize, S: NeighbourSearch<T, D>>(
    search: &mut S,
    positions: &[Vector<T, D>],
) -> BTreeMap<(u32, u32), Vector<T, D>> {
    let perm: Permutation = search.update(positions).expect("update").clone();
    let mut sorted = positions.to_vec();
    perm.apply(&mut sorted, &mut Vec::new());
    let mut found = BTreeMap::new();
    for i in 0..sorted.len() {
        search.for_each_neighbour(&sorted, i, |n| {
            assert!(n.distance <= search.radius());
            let key = (perm.old_index(i) as u32, perm.old_index(n.index) as u32);
            assert!(
                found.insert(key, n.offset).is_none(),
                "pair {key:?} visited twice"
            );
        });
    }
    found
}

fn assert_same_pairs<T: Real, const D: usize>(
    positions: &[Vector<T, D>],
    min: Vector<T, D>,
    max: Vector<T, D>,
    radius: T,
    cell_size: T,
) -> usize {
    let mut brute = BruteForce::new(radius).unwrap();
    let expected = pairs(&mut brute, positions);
    // Finer cells with a wider stencil must find the same pairs.
    for subdivision in [2, 3] {
        let mut fine = CellList::with_subdivision(min, max, radius, subdivision).unwrap();
        let got = pairs(&mut fine, positions);
        assert_eq!(
            got.keys().collect::<Vec<_>>(),
            expected.keys().collect::<Vec<_>>(),
            "{D}D, {subdivision} cells per radius"
        );
    }
    let mut cells = CellList::with_cell_size(min, max, radius, cell_size).unwrap();
    let got = pairs(&mut cells, positions);
    let missing: Vec<_> = expected
        .keys()
        .filter(|k| !got.contains_key(k))
        .take(5)
        .collect();
    let extra: Vec<_> = got
        .keys()
        .filter(|k| !expected.contains_key(k))
        .take(5)
        .collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "{D}D: {} pairs expected, {} found; missing {missing:?}, extra {extra:?}",
        expected.len(),
        got.len()
    );
    for (key, offset) in &got {
        let (i, j) = (key.0 as usize, key.1 as usize);
        assert_eq!(
            *offset,
            positions[i] - positions[j],
            "offset of pair {key:?}"
        );
    }
    got.len()
}

fn random_cloud<T: Real, const D: usize>(
    n: usize,
    lo: f64,
    hi: f64,
    seed: u64,
) -> Vec<Vector<T, D>> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| Vector::from_fn(|_, _| T::of(rng.gen_range(lo..=hi))))
        .collect()
}

fn lattice<T: Real, const D: usize>(per_axis: usize, spacing: f64) -> Vec<Vector<T, D>> {
    (0..per_axis.pow(D as u32))
        .map(|flat| {
            let mut rest = flat;
            Vector::from_fn(|_, _| {
                let k = rest % per_axis;
                rest /= per_axis;
                T::of(k as f64 * spacing)
            })
        })
        .collect()
}

fn cases<T: Real, const D: usize>() {
    let zero = Vector::<T, D>::zeros();
    let one = Vector::<T, D>::repeat(T::one());
    let r = T::of(0.1);

    // Empty set and a single particle: no pairs, no panic.
    assert_eq!(assert_same_pairs::<T, D>(&[], zero, one, r, r), 0);
    assert_eq!(
        assert_same_pairs(&[Vector::repeat(T::of(0.5))], zero, one, r, r),
        0
    );

    // Random clouds, cell = radius and cell > radius.
    let cloud = random_cloud::<T, D>(if D == 2 { 3000 } else { 4000 }, 0.0, 1.0, 7 + D as u64);
    assert!(assert_same_pairs(&cloud, zero, one, r, r) > 1000);
    assert!(assert_same_pairs(&cloud, zero, one, r, T::of(0.17)) > 1000);

    // All particles in one cell: every particle neighbours every other.
    let clump = random_cloud::<T, D>(200, 0.40, 0.45, 11);
    assert_eq!(assert_same_pairs(&clump, zero, one, r, r), 200 * 199);

    // A lattice whose spacing equals the cell size and the radius: every particle sits exactly
    // on cell faces, the outermost ones on the grid bounds, and nearest neighbours are exactly
    // one radius apart.
    let spacing = 0.1;
    let per_axis = 11; // 0.0, 0.1, …, 1.0: the last layer lies on `max`
    let grid = lattice::<T, D>(per_axis, spacing);
    let found = assert_same_pairs(&grid, zero, one, T::of(spacing), T::of(spacing));
    assert!(found >= 2 * D * (per_axis - 1) * per_axis.pow(D as u32 - 1) / 2);

    // A degenerate box (extent 0 on every axis) with all particles on it.
    let point = vec![Vector::<T, D>::repeat(T::of(0.3)); 5];
    let p = Vector::<T, D>::repeat(T::of(0.3));
    assert_eq!(assert_same_pairs(&point, p, p, r, r), 20);
}

#[test]
fn cell_list_matches_brute_force_2d_f64() {
    cases::<f64, 2>();
}

#[test]
fn cell_list_matches_brute_force_3d_f64() {
    cases::<f64, 3>();
}

#[test]
fn cell_list_matches_brute_force_2d_f32() {
    cases::<f32, 2>();
}

#[test]
fn cell_list_matches_brute_force_3d_f32() {
    cases::<f32, 3>();
}

#[test]
fn large_f32_grid_keeps_every_pair() {
    // Many cells per axis in f32 is where rounding in (x − min)/cell could lose pairs at
    // exactly one radius: 801 lattice points of spacing = radius on [−3, 5].
    let spacing = 0.01;
    let positions: Vec<Vector<f32, 2>> = (0..801)
        .flat_map(|i| {
            (0..3).map(move |j| {
                Vector::from([(-3.0 + 0.01 * i as f64) as f32, (j as f64 * spacing) as f32])
            })
        })
        .collect();
    let min = Vector::from([-3.0f32, 0.0]);
    let max = Vector::from([5.0f32, 0.05]);
    let r = spacing as f32;
    let mut cells = CellList::new(min, max, r).unwrap();
    let got = pairs(&mut cells, &positions);
    let expected = pairs(&mut BruteForce::new(r).unwrap(), &positions);
    assert_eq!(got.len(), expected.len());
}

#[test]
fn point_queries_match_brute_force() {
    let positions = random_cloud::<f64, 3>(2000, 0.0, 1.0, 3);
    let zero = Vector::zeros();
    let one = Vector::repeat(1.0);
    let mut cells = CellList::new(zero, one, 0.15).unwrap();
    let perm = cells.update(&positions).unwrap().clone();
    let mut sorted = positions.clone();
    perm.apply(&mut sorted, &mut Vec::new());
    let probes = random_cloud::<f64, 3>(50, -0.2, 1.2, 5); // some outside the grid
    for p in &probes {
        let mut from_cells = Vec::new();
        cells.visit_near_point(&sorted, p, &mut |n| {
            from_cells.push(perm.old_index(n.index))
        });
        from_cells.sort_unstable();
        let brute: Vec<usize> = (0..positions.len())
            .filter(|&j| (p - positions[j]).norm_squared() <= 0.15 * 0.15)
            .collect();
        assert_eq!(from_cells, brute, "near {p:?}");
    }
}

#[test]
fn sort_is_stable_and_independent_of_thread_count() {
    let positions = random_cloud::<f32, 3>(100_000, 0.0, 1.0, 9);
    let build = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut cells = CellList::new(Vector::zeros(), Vector::repeat(1.0f32), 0.03).unwrap();
            cells.update(&positions).unwrap().clone()
        })
    };
    let serial = build(1);
    assert_eq!(serial, build(4));
    assert_eq!(serial, build(3));
    // Stable: within each cell, input order is kept.
    let mut cells = CellList::new(Vector::zeros(), Vector::repeat(1.0f32), 0.03).unwrap();
    cells.update(&positions).unwrap();
    let [nx, ny, nz] = cells.cells_per_axis();
    let mut covered = 0;
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let range = cells.cell_particles([x, y, z]);
                covered += range.len();
                let olds: Vec<u32> = range.map(|k| serial.order()[k]).collect();
                assert!(olds.windows(2).all(|w| w[0] < w[1]), "cell {x},{y},{z}");
            }
        }
    }
    assert_eq!(covered, positions.len());
    assert!(cells.cell_particles([nx, 0, 0]).is_empty());
    assert!(cells.cell_particles([0, ny + 5, 0]).is_empty());
}

#[test]
fn reused_cell_list_forgets_old_particles() {
    let zero = Vector::<f64, 2>::zeros();
    let one = Vector::repeat(1.0);
    let mut cells = CellList::new(zero, one, 0.2).unwrap();
    let many = random_cloud::<f64, 2>(500, 0.0, 1.0, 1);
    let few = random_cloud::<f64, 2>(40, 0.0, 1.0, 2);
    pairs(&mut cells, &many);
    let again = pairs(&mut cells, &few);
    let expected = pairs(&mut BruteForce::new(0.2).unwrap(), &few);
    assert_eq!(
        again.keys().collect::<Vec<_>>(),
        expected.keys().collect::<Vec<_>>()
    );
}

#[test]
fn particles_outside_the_grid_are_reported_not_dropped() {
    let mut cells = CellList::new(Vector::<f64, 3>::zeros(), Vector::repeat(1.0), 0.1).unwrap();
    let mut positions = random_cloud::<f64, 3>(100, 0.0, 1.0, 4);
    positions[17].x = 1.0 + 1e-9;
    positions[60].z = -0.5;
    match cells.update(&positions) {
        Err(NeighbourError::OutsideGrid {
            count,
            first_index,
            position,
        }) => {
            assert_eq!(count, 2);
            assert_eq!(first_index, 17);
            assert_eq!(position[0], 1.0 + 1e-9);
        }
        other => panic!("expected OutsideGrid, got {other:?}"),
    }
    assert_eq!(
        cells.len(),
        0,
        "a failed update must not leave a usable search"
    );
    let message = NeighbourError::OutsideGrid {
        count: 2,
        first_index: 17,
        position: vec![1.0],
    }
    .to_string();
    assert!(
        message.contains("2 particle(s)") && message.contains("particle 17"),
        "{message}"
    );
}

#[test]
fn bad_input_gives_typed_errors_that_name_the_value() {
    let zero = Vector::<f32, 2>::zeros();
    let one = Vector::repeat(1.0f32);
    for radius in [0.0f32, -0.5, f32::NAN] {
        let err = CellList::new(zero, one, radius).unwrap_err();
        assert!(err.to_string().contains("`radius`"), "{err}");
        assert!(BruteForce::<f32, 2>::new(radius).is_err());
    }
    let err = CellList::new(zero, one, -0.5).unwrap_err();
    assert!(err.to_string().contains("-0.5"), "{err}");
    let err = CellList::with_cell_size(zero, one, 0.2, 0.1).unwrap_err();
    assert!(err.to_string().contains("`cell_size` = 0.1"), "{err}");
    let err = CellList::new(one, zero, 0.1).unwrap_err();
    assert!(err.to_string().contains("`max`"), "{err}");
    assert!(matches!(
        CellList::new(zero, Vector::repeat(1e6f32), 1e-3),
        Err(NeighbourError::GridTooLarge { .. })
    ));
    assert!(CellList::<f64, 1>::new(Vector::zeros(), Vector::repeat(1.0), 0.1).is_err());
    let err = CellList::with_subdivision(zero, one, 0.1, 0).unwrap_err();
    assert!(err.to_string().contains("`subdivision` = 0"), "{err}");

    let mut cells = CellList::new(zero, one, 0.1).unwrap();
    let positions = [Vector::from([0.5f32, 0.5]), Vector::from([0.2, f32::NAN])];
    assert_eq!(
        cells.update(&positions).unwrap_err(),
        NeighbourError::NonFinitePosition { index: 1 }
    );
    let mut brute = BruteForce::new(0.1f32).unwrap();
    assert_eq!(
        brute.update(&positions).unwrap_err(),
        NeighbourError::NonFinitePosition { index: 1 }
    );
}

/// The pair schedule of `CellList`: forward neighbours visit every brute-force pair exactly once
/// (from one of its two particles), the slabs partition the particles, and the forward
/// neighbours of a particle in slab k lie in slab k or k + 1 (what makes the two-colour
/// parallel schedule free of write conflicts). Boxes elongated along each axis in turn, so that
/// every axis serves as the slab axis; 1 to 3 cells per radius.
fn forward_pairs_and_slabs<T: Real, const D: usize>() {
    let r = T::of(0.1);
    for long_axis in 0..D {
        let mut max = Vector::<T, D>::repeat(T::of(0.5));
        max[long_axis] = T::of(1.3);
        let cloud: Vec<Vector<T, D>> = random_cloud::<T, D>(3000, 0.0, 1.0, 3 + long_axis as u64)
            .into_iter()
            .map(|x| x.zip_map(&max, |a, b| a * b))
            .collect();
        let mut brute = BruteForce::new(r).unwrap();
        let expected = pairs(&mut brute, &cloud);
        for subdivision in [1, 2, 3] {
            let mut cells =
                CellList::with_subdivision(Vector::zeros(), max, r, subdivision).unwrap();
            assert_eq!(cells.slab_axis(), long_axis);
            let perm = cells.update(&cloud).unwrap().clone();
            let mut sorted = cloud.clone();
            perm.apply(&mut sorted, &mut Vec::new());

            let mut slab_of = vec![usize::MAX; sorted.len()];
            for slab in 0..cells.slab_count() {
                cells.for_each_slab_range(slab, |range| {
                    for i in range {
                        assert_eq!(slab_of[i], usize::MAX, "particle {i} in two slabs");
                        slab_of[i] = slab;
                    }
                });
            }
            assert!(
                slab_of.iter().all(|&s| s != usize::MAX),
                "a particle in no slab"
            );

            // The batches of `for_each_forward_batch` are the same indices in the same order
            // (what makes the vectorised pair pass give the per-neighbour pass's bits), none
            // longer than FORWARD_BATCH; BruteForce gets the trait's default.
            let mut most_batches = 0;
            for i in 0..sorted.len() {
                most_batches = most_batches.max(assert_same_forward_batches(&cells, &sorted, i));
                assert_same_forward_batches(&brute, &cloud, i);
            }
            if D == 2 {
                // ~72 forward neighbours on average in 2D: batches do get cut.
                assert!(most_batches > 1, "no particle filled a batch");
            }

            let mut found = BTreeMap::new();
            for i in 0..sorted.len() {
                cells.for_each_forward_neighbour(&sorted, i, |n| {
                    let j = n.index;
                    assert!(
                        slab_of[j] == slab_of[i] || slab_of[j] == slab_of[i] + 1,
                        "forward neighbour two slabs away"
                    );
                    assert_eq!(n.offset, sorted[i] - sorted[j]);
                    let (a, b) = (perm.old_index(i) as u32, perm.old_index(j) as u32);
                    assert!(found.insert((a, b), ()).is_none());
                    assert!(
                        found.insert((b, a), ()).is_none(),
                        "pair ({a}, {b}) visited from both sides"
                    );
                });
            }
            assert_eq!(
                found.keys().collect::<Vec<_>>(),
                expected.keys().collect::<Vec<_>>(),
                "{D}D, long axis {long_axis}, {subdivision} cells per radius"
            );
        }
    }
}

fn assert_same_forward_batches<T: Real, const D: usize, S: PairSchedule<T, D>>(
    search: &S,
    positions: &[Vector<T, D>],
    i: usize,
) -> usize {
    let mut one_by_one = Vec::new();
    search.for_each_forward_neighbour(positions, i, |n| one_by_one.push(n.index as u32));
    let (mut batched, mut batches) = (Vec::new(), 0);
    search.for_each_forward_batch(positions, i, |batch| {
        assert!(
            !batch.is_empty() && batch.len() <= FORWARD_BATCH,
            "{}",
            batch.len()
        );
        batched.extend_from_slice(batch);
        batches += 1;
    });
    assert_eq!(batched, one_by_one, "particle {i}");
    batches
}

#[test]
fn forward_neighbours_visit_each_pair_once_2d_f64() {
    forward_pairs_and_slabs::<f64, 2>();
}

#[test]
fn forward_neighbours_visit_each_pair_once_3d_f32() {
    forward_pairs_and_slabs::<f32, 3>();
}

/// `for_each_neighbour_within` of a cell list (which scans only the cells within the radius)
/// hands out exactly the neighbours of `for_each_neighbour` within that radius, in the same
/// order and with the same bits, for cells of one, a half and a third of the search radius, a
/// radius from a tenth of the search radius to above it, and particles on the grid's bounds
/// and cell faces (the lattice); the trait's default (filtering) agrees for brute force. After
/// the particles move by up to `s`, a query of `r + s` still finds every pair within `r`.
fn within_radius_queries<T: Real, const D: usize>() {
    let radius = 0.1;
    let lo = Vector::<T, D>::zeros();
    let hi = Vector::<T, D>::from_element(T::of(1.0));
    let clouds = [
        random_cloud::<T, D>(1500, 0.0, 1.0, 17),
        lattice::<T, D>(if D == 2 { 21 } else { 9 }, 0.05),
    ];
    let mut compared = 0usize;
    for positions in &clouds {
        for subdivision in [1, 2, 3] {
            let mut cells =
                CellList::with_subdivision(lo, hi, T::of(radius), subdivision).expect("grid");
            let perm = cells.update(positions).expect("update").clone();
            let sorted: Vec<_> = (0..positions.len())
                .map(|k| positions[perm.old_index(k)])
                .collect();
            let mut brute = BruteForce::new(T::of(radius)).expect("radius");
            brute.update(&sorted).expect("update");
            for fraction in [0.1, 0.35, 0.5, 0.85, 1.0, 1.5] {
                let within = T::of(radius * fraction);
                for i in 0..sorted.len() {
                    let mut filtered = Vec::new();
                    cells.for_each_neighbour(&sorted, i, |nb| {
                        if nb.distance <= within {
                            filtered.push(nb);
                        }
                    });
                    let mut scanned = Vec::new();
                    cells.for_each_neighbour_within(&sorted, i, within, |nb| scanned.push(nb));
                    assert_eq!(scanned, filtered, "particle {i}, radius {fraction} r");
                    let mut by_brute = Vec::new();
                    brute.for_each_neighbour_within(&sorted, i, within, |nb| by_brute.push(nb));
                    assert_eq!(by_brute, filtered, "brute force, particle {i}");
                    compared += filtered.len();
                }
            }
        }
    }
    assert!(compared > 10_000, "{compared} neighbours compared");

    // Motion after the update, by up to s: the query of r + s keeps every pair within r.
    let (r, s) = (0.05, 0.01);
    let positions = random_cloud::<T, D>(1500, 0.02, 0.98, 5);
    let mut cells = CellList::with_subdivision(lo, hi, T::of(radius), 2).expect("grid");
    let perm = cells.update(&positions).expect("update").clone();
    let mut rng = StdRng::seed_from_u64(9);
    let moved: Vec<Vector<T, D>> = (0..positions.len())
        .map(|k| {
            let step = Vector::<f64, D>::from_fn(|_, _| rng.gen_range(-1.0..=1.0));
            let step = step * (s / step.norm().max(1e-12) * rng.gen_range(0.0..=1.0));
            positions[perm.old_index(k)] + step.map(T::of)
        })
        .collect();
    let mut brute = BruteForce::new(T::of(radius)).expect("radius");
    brute.update(&moved).expect("update");
    let mut close_pairs = 0;
    for i in 0..moved.len() {
        let mut expected = Vec::new();
        brute.for_each_neighbour(&moved, i, |nb| {
            if nb.distance <= T::of(r) {
                expected.push(nb.index);
            }
        });
        let mut found = Vec::new();
        cells.for_each_neighbour_within(&moved, i, T::of(r + s), |nb| {
            if nb.distance <= T::of(r) {
                found.push(nb.index);
            }
        });
        assert_eq!(found, expected, "moved particle {i}");
        close_pairs += found.len();
    }
    assert!(close_pairs > 1000, "{close_pairs}");
}

#[test]
fn within_radius_queries_match_the_filtered_search_2d_f64() {
    within_radius_queries::<f64, 2>();
}

#[test]
fn within_radius_queries_match_the_filtered_search_3d_f32() {
    within_radius_queries::<f32, 3>();
}
