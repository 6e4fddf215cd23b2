//! Triangle meshes for the ray caster: a bounding-volume hierarchy over the triangles and the
//! Möller–Trumbore ray test. A face mesh has ~900 triangles and a face covers thousands of
//! pixels with several samples each, so testing every triangle per ray would dominate a render;
//! the hierarchy makes a ray cost a few dozen box and triangle tests.

/// A ray hit: distance along the (not necessarily unit) direction, the triangle and the
/// barycentric weights of its second and third vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub triangle: u32,
    pub b1: f32,
    pub b2: f32,
}

#[derive(Debug, Clone, Copy)]
struct Aabb {
    min: [f32; 3],
    max: [f32; 3],
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: [f32::MAX; 3],
        max: [f32::MIN; 3],
    };

    fn grow(&mut self, p: &[f32; 3]) {
        self.min = std::array::from_fn(|k| self.min[k].min(p[k]));
        self.max = std::array::from_fn(|k| self.max[k].max(p[k]));
    }

    /// Entry distance of the ray into the box (slab test), if it enters before `t_max`.
    fn entry(&self, o: &[f32; 3], inv_d: &[f32; 3], t_max: f32) -> Option<f32> {
        let (mut t0, mut t1) = (0.0f32, t_max);
        for k in 0..3 {
            if inv_d[k].is_infinite() {
                // A ray parallel to the slab: inside it for every t, or never.
                if o[k] < self.min[k] || o[k] > self.max[k] {
                    return None;
                }
                continue;
            }
            let a = (self.min[k] - o[k]) * inv_d[k];
            let b = (self.max[k] - o[k]) * inv_d[k];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
            if t0 > t1 {
                return None;
            }
        }
        Some(t0)
    }
}

/// Node `i` holds either two children (`first` = left child, right = left + 1) or a leaf run of
/// `count` triangles starting at `first` in the reordered index list.
#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    first: u32,
    count: u32,
}

/// Triangles per leaf: small enough that a leaf costs little, large enough to keep the tree low.
const LEAF_SIZE: usize = 4;

/// An indexed triangle mesh with its hierarchy, built once per pose.
#[derive(Debug, Clone)]
pub struct TriangleMesh {
    pub positions: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    nodes: Vec<Node>,
    order: Vec<u32>,
}

impl TriangleMesh {
    /// Builds the hierarchy by median splits along the longest axis of the centroids. Indices
    /// must be in range (the caller builds them from its own vertex list).
    pub fn new(positions: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        let centroids: Vec<[f32; 3]> = triangles
            .iter()
            .map(|t| std::array::from_fn(|k| t.iter().map(|&v| positions[v as usize][k]).sum::<f32>() / 3.0))
            .collect();
        let mut mesh = Self {
            positions,
            order: (0..triangles.len() as u32).collect(),
            triangles,
            nodes: Vec::new(),
        };
        if !mesh.triangles.is_empty() {
            mesh.nodes.push(Node {
                bounds: Aabb::EMPTY,
                first: 0,
                count: 0,
            });
            mesh.split(0, 0, mesh.triangles.len(), &centroids);
        }
        mesh
    }

    fn split(&mut self, node: usize, start: usize, end: usize, centroids: &[[f32; 3]]) {
        let mut bounds = Aabb::EMPTY;
        let mut spread = Aabb::EMPTY;
        for &t in &self.order[start..end] {
            for &v in &self.triangles[t as usize] {
                bounds.grow(&self.positions[v as usize]);
            }
            spread.grow(&centroids[t as usize]);
        }
        self.nodes[node].bounds = bounds;
        if end - start <= LEAF_SIZE {
            self.nodes[node].first = start as u32;
            self.nodes[node].count = (end - start) as u32;
            return;
        }
        let axis = (0..3)
            .max_by(|&a, &b| (spread.max[a] - spread.min[a]).total_cmp(&(spread.max[b] - spread.min[b])))
            .unwrap_or(0);
        let mid = (start + end) / 2;
        self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        let left = self.nodes.len();
        let child = Node {
            bounds: Aabb::EMPTY,
            first: 0,
            count: 0,
        };
        self.nodes.extend([child, child]);
        self.nodes[node].first = left as u32;
        self.split(left, start, mid, centroids);
        self.split(left + 1, mid, end, centroids);
    }

    /// The nearest hit with 0 < t < `t_max` of the ray o + t·d, either side of a triangle.
    pub fn intersect(&self, o: &[f32; 3], d: &[f32; 3], t_max: f32) -> Option<TriangleHit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv_d = d.map(|x| 1.0 / x);
        let mut best: Option<TriangleHit> = None;
        let mut limit = t_max;
        // The tree is a balanced median split: 64 levels cover any mesh that fits in memory.
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = self.nodes[stack[top] as usize];
            if node.bounds.entry(o, &inv_d, limit).is_none() {
                continue;
            }
            if node.count > 0 {
                let run = node.first as usize..(node.first + node.count) as usize;
                for &tri in &self.order[run] {
                    if let Some(hit) = self.triangle_hit(tri, o, d, limit) {
                        limit = hit.t;
                        best = Some(hit);
                    }
                }
            } else if top + 2 <= stack.len() {
                stack[top] = node.first;
                stack[top + 1] = node.first + 1;
                top += 2;
            }
        }
        best
    }

    /// Möller–Trumbore.
    fn triangle_hit(&self, tri: u32, o: &[f32; 3], d: &[f32; 3], t_max: f32) -> Option<TriangleHit> {
        let [a, b, c] = self.triangles[tri as usize].map(|v| self.positions[v as usize]);
        let e1 = sub(&b, &a);
        let e2 = sub(&c, &a);
        let p = cross(d, &e2);
        let det = dot(&e1, &p);
        if det.abs() < 1e-12 {
            return None;
        }
        let inv = 1.0 / det;
        let s = sub(o, &a);
        let b1 = dot(&s, &p) * inv;
        if !(0.0..=1.0).contains(&b1) {
            return None;
        }
        let q = cross(&s, &e1);
        let b2 = dot(d, &q) * inv;
        if b2 < 0.0 || b1 + b2 > 1.0 {
            return None;
        }
        let t = dot(&e2, &q) * inv;
        (t > 0.0 && t < t_max).then_some(TriangleHit {
            t,
            triangle: tri,
            b1,
            b2,
        })
    }
}

pub fn sub(a: &[f32; 3], b: &[f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn dot(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: &[f32; 3], b: &[f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid of 2·n² triangles on the plane z = depth(x, y): every ray's nearest hit found by the
    /// hierarchy must be the one a brute-force scan over all triangles finds.
    #[test]
    fn hierarchy_finds_what_brute_force_finds() {
        let n = 12;
        let depth = |x: f32, y: f32| 100.0 + 10.0 * (x * 0.1).sin() * (y * 0.07).cos();
        let mut positions = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = (i as f32 * 10.0 - 60.0, j as f32 * 10.0 - 60.0);
                positions.push([x, y, depth(x, y)]);
            }
        }
        let mut triangles = Vec::new();
        let at = |i: u32, j: u32| j * (n + 1) + i;
        for j in 0..n {
            for i in 0..n {
                triangles.push([at(i, j), at(i + 1, j), at(i, j + 1)]);
                triangles.push([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        // A second, nearer layer over part of it: occlusion must pick the nearer one.
        let base = positions.len() as u32;
        positions.extend([[-20.0, -20.0, 50.0], [30.0, -20.0, 50.0], [-20.0, 30.0, 50.0]]);
        triangles.push([base, base + 1, base + 2]);
        let mesh = TriangleMesh::new(positions, triangles);
        let mut rays = 0;
        for j in 0..40 {
            for i in 0..40 {
                let d = [(i as f32 - 20.0) * 0.03, (j as f32 - 20.0) * 0.03, 1.0];
                let got = mesh.intersect(&[0.0; 3], &d, f32::MAX);
                let want = (0..mesh.triangles.len() as u32)
                    .filter_map(|t| mesh.triangle_hit(t, &[0.0; 3], &d, f32::MAX))
                    .min_by(|a, b| a.t.total_cmp(&b.t));
                // A ray through a shared edge hits both triangles at the same t: compare t.
                match (got, want) {
                    (Some(g), Some(w)) => assert!((g.t - w.t).abs() < 1e-4, "ray ({i}, {j}): {g:?} vs {w:?}"),
                    (g, w) => assert_eq!(g.is_some(), w.is_some(), "ray ({i}, {j})"),
                }
                rays += got.is_some() as u32;
            }
        }
        assert!(rays > 1000, "most rays hit the grid: {rays}");
        let centre = mesh.intersect(&[0.0; 3], &[0.0, 0.0, 1.0], f32::MAX).unwrap();
        assert_eq!(
            centre.triangle,
            mesh.triangles.len() as u32 - 1,
            "the near layer occludes"
        );
        assert!((centre.t - 50.0).abs() < 1e-4);
        assert!(
            mesh.intersect(&[0.0; 3], &[0.0, 0.0, -1.0], f32::MAX).is_none(),
            "behind"
        );
        assert!(
            mesh.intersect(&[0.0; 3], &[0.0, 0.0, 1.0], 40.0).is_none(),
            "beyond t_max"
        );
    }
}
