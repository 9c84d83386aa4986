//! A bounding-volume hierarchy over axis-aligned boxes: built once by
//! median splits, queried with a box in O(log n + hits).

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: [f64::INFINITY; 3],
        max: [f64::NEG_INFINITY; 3],
    };

    pub fn from_points<'a>(pts: impl IntoIterator<Item = &'a [f64; 3]>) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in pts {
            b.include(*p);
        }
        b
    }

    pub fn include(&mut self, p: [f64; 3]) {
        for d in 0..3 {
            self.min[d] = self.min[d].min(p[d]);
            self.max[d] = self.max[d].max(p[d]);
        }
    }

    pub fn union(&self, o: &Aabb) -> Aabb {
        let mut b = *self;
        b.include(o.min);
        b.include(o.max);
        b
    }

    /// Grown by `margin` on every side.
    pub fn inflate(&self, margin: f64) -> Aabb {
        Aabb {
            min: self.min.map(|v| v - margin),
            max: self.max.map(|v| v + margin),
        }
    }

    /// Closed-box overlap (touching boxes overlap).
    #[inline]
    pub fn overlaps(&self, o: &Aabb) -> bool {
        (0..3).all(|d| self.min[d] <= o.max[d] && o.min[d] <= self.max[d])
    }

    pub fn center(&self) -> [f64; 3] {
        [0, 1, 2].map(|d| 0.5 * (self.min[d] + self.max[d]))
    }

    pub fn extent(&self) -> f64 {
        (0..3)
            .map(|d| self.max[d] - self.min[d])
            .fold(0.0, f64::max)
    }

    /// Largest absolute coordinate of the box.
    pub fn magnitude(&self) -> f64 {
        (0..3)
            .map(|d| self.max[d].abs().max(self.min[d].abs()))
            .fold(0.0, f64::max)
    }
}

#[derive(Debug, Clone)]
struct Node {
    bounds: Aabb,
    /// Leaf: items[start..start+count]; inner: children at `start` and `start + 1`.
    start: u32,
    count: u32,
}

/// A box tree over items 0..n.
#[derive(Debug, Clone)]
pub struct BoxTree {
    nodes: Vec<Node>,
    items: Vec<u32>,
}

const LEAF_SIZE: usize = 4;

impl BoxTree {
    pub fn new(boxes: &[Aabb]) -> BoxTree {
        let mut items: Vec<u32> = (0..boxes.len() as u32).collect();
        let centers: Vec<[f64; 3]> = boxes.iter().map(Aabb::center).collect();
        let mut nodes = vec![Node {
            bounds: Aabb::EMPTY,
            start: 0,
            count: 0,
        }];
        if !boxes.is_empty() {
            // Explicit stack: (node index, item range).
            let mut stack = vec![(0usize, 0usize, boxes.len())];
            while let Some((ni, lo, hi)) = stack.pop() {
                let bounds = items[lo..hi]
                    .iter()
                    .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]));
                nodes[ni].bounds = bounds;
                if hi - lo <= LEAF_SIZE {
                    nodes[ni].start = lo as u32;
                    nodes[ni].count = (hi - lo) as u32;
                    continue;
                }
                let mut cb = Aabb::EMPTY;
                for &i in &items[lo..hi] {
                    cb.include(centers[i as usize]);
                }
                let axis = (0..3)
                    .max_by(|&a, &b| (cb.max[a] - cb.min[a]).total_cmp(&(cb.max[b] - cb.min[b])))
                    .unwrap_or(0);
                let mid = (lo + hi) / 2;
                items[lo..hi].select_nth_unstable_by(mid - lo, |&a, &b| {
                    centers[a as usize][axis].total_cmp(&centers[b as usize][axis])
                });
                let left = nodes.len();
                for _ in 0..2 {
                    nodes.push(Node {
                        bounds: Aabb::EMPTY,
                        start: 0,
                        count: 0,
                    });
                }
                nodes[ni].start = left as u32;
                nodes[ni].count = 0;
                stack.push((left, lo, mid));
                stack.push((left + 1, mid, hi));
            }
        }
        BoxTree { nodes, items }
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Append to `out` every item whose box overlaps `query` (boxes of the
    /// items are not re-checked at the leaves: callers test the exact
    /// geometry anyway, and leaf boxes are tight for `LEAF_SIZE` items).
    pub fn query(&self, query: &Aabb, boxes: &[Aabb], out: &mut Vec<usize>) {
        if self.items.is_empty() {
            return;
        }
        let mut stack = [0u32; 64];
        let mut top = 1;
        stack[0] = 0;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if !node.bounds.overlaps(query) {
                continue;
            }
            if node.count > 0 {
                let s = node.start as usize;
                for &i in &self.items[s..s + node.count as usize] {
                    if boxes[i as usize].overlaps(query) {
                        out.push(i as usize);
                    }
                }
            } else {
                stack[top] = node.start;
                stack[top + 1] = node.start + 1;
                top += 2;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_matches_brute_force() {
        // Pseudo-random boxes from a fixed LCG.
        let mut s: u64 = 12345;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let boxes: Vec<Aabb> = (0..2000)
            .map(|_| {
                let c = [r(), r(), r()];
                let h = 0.02 * r();
                Aabb {
                    min: c.map(|v| v - h),
                    max: c.map(|v| v + h),
                }
            })
            .collect();
        let tree = BoxTree::new(&boxes);
        for _ in 0..200 {
            let c = [r(), r(), r()];
            let q = Aabb {
                min: c.map(|v| v - 0.05),
                max: c.map(|v| v + 0.05),
            };
            let mut hits = Vec::new();
            tree.query(&q, &boxes, &mut hits);
            hits.sort_unstable();
            let brute: Vec<usize> = (0..boxes.len())
                .filter(|&i| boxes[i].overlaps(&q))
                .collect();
            assert_eq!(hits, brute);
        }
    }
}
