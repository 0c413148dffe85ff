/// A reordering of particles: `new_index → old_index`.
///
/// A neighbour search sorts particles by cell so that neighbours sit close in memory;
/// every per-particle field must then follow the same permutation (see [`Reorder`]).
///
/// ```
/// use meshfree_core::Permutation;
/// let perm = Permutation::from_order(vec![2, 0, 1]).unwrap();
/// let mut field = vec!['a', 'b', 'c'];
/// let mut scratch = Vec::new();
/// perm.apply(&mut field, &mut scratch);
/// assert_eq!(field, ['c', 'a', 'b']);
/// ```
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Permutation {
    order: Vec<u32>,
}

impl Permutation {
    /// The identity on `n` elements.
    pub fn identity(n: usize) -> Self {
        Self {
            order: (0..n as u32).collect(),
        }
    }

    /// Builds a permutation from `order[new] = old`; `None` unless `order` is a permutation
    /// of `0..order.len()`.
    pub fn from_order(order: Vec<u32>) -> Option<Self> {
        let mut seen = vec![false; order.len()];
        for &old in &order {
            let slot = seen.get_mut(old as usize)?;
            if *slot {
                return None;
            }
            *slot = true;
        }
        Some(Self { order })
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// `true` for the permutation of no element.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// `order()[new]` is the old index of the element now at `new`.
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    /// Old index of the element at `new`.
    #[inline]
    pub fn old_index(&self, new: usize) -> usize {
        self.order[new] as usize
    }

    /// Mutable access to the raw order, for builders that fill it in place (the neighbour
    /// search writes a fresh counting-sort order here without allocating).
    ///
    /// The caller must leave a valid permutation behind.
    #[doc(hidden)]
    pub fn order_mut_unchecked(&mut self) -> &mut Vec<u32> {
        &mut self.order
    }

    /// `true` when no element moves.
    pub fn is_identity(&self) -> bool {
        self.order.iter().enumerate().all(|(i, &o)| i == o as usize)
    }

    /// Reorders `field` so that `field_new[k] = field_old[order[k]]`, using `scratch` as the
    /// second buffer (it is resized once and then reused, so repeated calls do not allocate).
    ///
    /// # Panics
    /// If `field.len()` differs from the permutation's length (a logic error of the caller).
    pub fn apply<X: Copy + Send + Sync>(&self, field: &mut Vec<X>, scratch: &mut Vec<X>) {
        assert_eq!(
            field.len(),
            self.order.len(),
            "permuted field has {} elements, the permutation {}",
            field.len(),
            self.order.len()
        );
        scratch.clear();
        scratch.extend(self.order.iter().map(|&old| field[old as usize]));
        std::mem::swap(field, scratch);
    }
}

/// Anything that stores one value per particle and can follow a [`Permutation`].
///
/// Solvers keep their own per-particle fields (accelerations, density rates, number
/// densities…); implementing `Reorder` for that bundle lets it follow the cell sort.
///
/// # Example
/// ```
/// use meshfree_core::{Permutation, Reorder};
///
/// /// A solver's own per-particle bookkeeping.
/// struct Rates { density_rate: Vec<f64>, tag: Vec<u8> }
/// impl Reorder for Rates {
///     fn reorder(&mut self, perm: &Permutation) {
///         let mut scratch = Vec::new();
///         perm.apply(&mut self.density_rate, &mut scratch);
///         let mut bytes = Vec::new();
///         perm.apply(&mut self.tag, &mut bytes);
///     }
/// }
/// let mut rates = Rates { density_rate: vec![0.0, 1.0, 2.0], tag: vec![b'a', b'b', b'c'] };
/// rates.reorder(&Permutation::from_order(vec![2, 0, 1]).unwrap());
/// assert_eq!((rates.density_rate, rates.tag), (vec![2.0, 0.0, 1.0], b"cab".to_vec()));
/// ```
pub trait Reorder {
    /// Applies `perm` to every per-particle field.
    fn reorder(&mut self, perm: &Permutation);
}
