//! The Gaussian map: the one owner of the Gaussian parameters (structure of arrays), of the MP
//! state — the only store of M — and of the per-Gaussian optimiser moments and densification
//! statistics. [`GaussianMap::extend`], [`GaussianMap::retain`] and [`GaussianMap::reorder`]
//! keep every array aligned.
//!
//! One M: `MpState::motion_prob` is it. The rasteriser's [`Gaussians`] also carries an M array
//! (it feeds `static_weight`); here that slot stays empty and [`GaussianMap::render`] moves M
//! into it for the call and back afterwards (no copy, nothing to keep in step).
//!
//! `reorder` sorts storage by the Morton code of the means (docs/mp.md: a shuffled 1M map costs
//! the MP engine 1.5×) and returns the old → new permutation, which every holder of a Gaussian
//! index must apply (map points' links: [`super::SlamMap::reorder_gaussians`] does both).

use crate::error::{CoreError, CoreResult};
use crate::mp::MpState;
use crate::raster::{Gaussians, Rasterizer, RenderCamera, RenderOptions, RenderOutput};

/// Adam's first and second moments of one parameter group, `width` floats per Gaussian.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Moments {
    pub width: usize,
    pub first: Vec<f32>,
    pub second: Vec<f32>,
}

impl Moments {
    fn new(width: usize) -> Self {
        Self {
            width,
            ..Self::default()
        }
    }

    fn resize(&mut self, n: usize) {
        self.first.resize(n * self.width, 0.0);
        self.second.resize(n * self.width, 0.0);
    }
}

/// Adam moments of every optimised parameter group.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OptimiserMoments {
    pub means: Moments,
    pub log_scales: Moments,
    pub quats: Moments,
    pub opacity_logits: Moments,
    /// 3 floats per SH coefficient.
    pub sh: Moments,
}

impl OptimiserMoments {
    fn new(sh_coeffs: usize) -> Self {
        Self {
            means: Moments::new(3),
            log_scales: Moments::new(3),
            quats: Moments::new(4),
            opacity_logits: Moments::new(1),
            sh: Moments::new(3 * sh_coeffs),
        }
    }

    fn groups_mut(&mut self) -> [&mut Moments; 5] {
        [
            &mut self.means,
            &mut self.log_scales,
            &mut self.quats,
            &mut self.opacity_logits,
            &mut self.sh,
        ]
    }
}

/// 3DGS densification statistics per Gaussian.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DensifyStats {
    /// Σ ‖∂L/∂(projected mean)‖ over the views it was visible in.
    pub grad_accum: Vec<f32>,
    /// Views counted in `grad_accum`.
    pub views: Vec<u32>,
    /// Largest screen radius (px) seen.
    pub max_radius: Vec<f32>,
    /// How much the Gaussian contributes: an exponential moving average of its summed blending
    /// weight over the renders it took part in (the budget relocates the smallest first).
    pub contribution: Vec<f32>,
    /// Consecutive keyframes whose sensor depth saw through the mean (free-space carving;
    /// reset by a keyframe whose depth agrees with it).
    pub free_space_views: Vec<u8>,
    /// Consecutive keyframes whose epipolar (depth-transfer) check found the Gaussian static
    /// while M labelled it dynamic (static recovery, paper §C; reset by a failed check).
    pub recovered_views: Vec<u8>,
}

/// Where each Gaussian came from (diagnostics and evaluation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GaussianOrigin {
    /// The keyframe it was created at.
    pub keyframe: u32,
    /// The pixel it was seeded from.
    pub pixel: [u32; 2],
}

/// Contribution a new Gaussian starts with: large enough that it is not relocated before it
/// has been rendered a few times (blending weight summed over ~16 pixels).
pub const NEW_CONTRIBUTION: f32 = 16.0;

/// Where [`GaussianMap::insert`] put each new Gaussian, and the slots it took over.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Insertion {
    /// Index of each inserted Gaussian (in input order, after any subsampling).
    pub slots: Vec<u32>,
    /// Existing Gaussians overwritten (relocated) by the insertion.
    pub replaced: Vec<u32>,
}

/// The rows `keep` of `g` (SH rows of `c` coefficients).
fn select(g: &Gaussians, keep: &[usize], c: usize) -> Gaussians {
    let mut out = Gaussians::default();
    for &i in keep {
        out.means.push(g.means[i]);
        out.log_scales.push(g.log_scales[i]);
        out.quats.push(g.quats[i]);
        out.opacity_logits.push(g.opacity_logits[i]);
        out.sh.extend_from_slice(&g.sh[i * c..(i + 1) * c]);
        out.motion_prob.push(g.motion_prob[i]);
    }
    out
}

/// The Gaussian map.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct GaussianMap {
    /// Parameters; `params.motion_prob` is empty at rest (M lives in `mp`).
    params: Gaussians,
    sh_coeffs: usize,
    mp: MpState,
    moments: OptimiserMoments,
    densify: DensifyStats,
    origin: Vec<GaussianOrigin>,
}

/// A permutation: `old_to_new[i]` is the new index of the Gaussian stored at `i`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Permutation {
    pub old_to_new: Vec<u32>,
}

impl Permutation {
    /// The permutation that puts old index `order[k]` at position k.
    fn from_order(order: &[usize]) -> Self {
        let mut old_to_new = vec![0u32; order.len()];
        for (new, &old) in order.iter().enumerate() {
            old_to_new[old] = new as u32;
        }
        Self { old_to_new }
    }

    /// As the optional form [`super::KeyframeStore::remap_gaussians`] takes.
    pub fn as_remap(&self) -> Vec<Option<u32>> {
        self.old_to_new.iter().map(|&n| Some(n)).collect()
    }
}

/// Spreads the low 21 bits of `x` to every third bit.
fn spread_bits(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// 63-bit Morton code of `p` quantised to 2²¹ cells per axis of the box [lo, hi].
pub fn morton_code(p: [f32; 3], lo: [f32; 3], hi: [f32; 3]) -> u64 {
    let q = |a: usize| {
        let extent = (hi[a] - lo[a]).max(f32::MIN_POSITIVE);
        let t = ((p[a] - lo[a]) / extent).clamp(0.0, 1.0);
        (f64::from(t) * f64::from((1u32 << 21) - 1)) as u64
    };
    spread_bits(q(0)) | (spread_bits(q(1)) << 1) | (spread_bits(q(2)) << 2)
}

/// Grows `v`'s capacity to exactly `elements` when it holds fewer.
fn reserve_to<T>(v: &mut Vec<T>, elements: usize) {
    if v.capacity() < elements {
        v.reserve_exact(elements - v.len());
    }
}

/// `v` (rows of `width` values) reordered so that row k is old row `order[k]`.
fn permute<T: Copy>(v: &mut Vec<T>, order: &[usize], width: usize) {
    if v.is_empty() {
        return;
    }
    // The capacity stays: a map that shrank refills without reallocating.
    let mut out = Vec::with_capacity(v.capacity());
    for &i in order {
        out.extend_from_slice(&v[i * width..(i + 1) * width]);
    }
    *v = out;
}

impl GaussianMap {
    /// An empty map whose Gaussians carry `sh_degree` SH bands (0..=3).
    pub fn new(sh_degree: u32) -> CoreResult<Self> {
        if sh_degree > 3 {
            return Err(CoreError::InvalidParameter {
                what: "sh_degree".into(),
                reason: format!("must be 0..=3, got {sh_degree}"),
            });
        }
        let sh_coeffs = ((sh_degree + 1) * (sh_degree + 1)) as usize;
        Ok(Self {
            params: Gaussians::default(),
            sh_coeffs,
            mp: MpState::new(0, 0.0)?,
            moments: OptimiserMoments::new(sh_coeffs),
            densify: DensifyStats::default(),
            origin: Vec::new(),
        })
    }

    pub fn len(&self) -> usize {
        self.params.means.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// SH coefficients per Gaussian.
    pub fn sh_coeffs(&self) -> usize {
        self.sh_coeffs
    }

    /// The parameters (the `motion_prob` field is empty: read M from [`Self::motion_prob`]).
    pub fn params(&self) -> &Gaussians {
        &self.params
    }

    /// Mutable parameters for the optimiser; their lengths must not change (use
    /// `extend` / `retain`), which [`Self::render`] checks.
    pub fn params_mut(&mut self) -> &mut Gaussians {
        &mut self.params
    }

    /// M ∈ [0, 1], per Gaussian.
    pub fn motion_prob(&self) -> &[f32] {
        &self.mp.motion_prob
    }

    /// The MP state (the engine updates it in place).
    pub fn mp(&self) -> &MpState {
        &self.mp
    }

    pub fn mp_mut(&mut self) -> &mut MpState {
        &mut self.mp
    }

    pub fn moments(&self) -> &OptimiserMoments {
        &self.moments
    }

    pub fn moments_mut(&mut self) -> &mut OptimiserMoments {
        &mut self.moments
    }

    pub fn densify_stats(&self) -> &DensifyStats {
        &self.densify
    }

    pub fn densify_stats_mut(&mut self) -> &mut DensifyStats {
        &mut self.densify
    }

    /// The parameters and the statistics at once (the statistics are per-view functions of
    /// the parameters).
    pub fn params_and_stats_mut(&mut self) -> (&Gaussians, &mut DensifyStats) {
        (&self.params, &mut self.densify)
    }

    /// Zeroes Gaussian `i`'s Adam moments (a new Gaussian in an old slot starts fresh).
    pub fn reset_moments(&mut self, i: usize) {
        for m in self.moments.groups_mut() {
            let w = m.width;
            if let (Some(first), Some(second)) = (
                m.first.get_mut(i * w..(i + 1) * w),
                m.second.get_mut(i * w..(i + 1) * w),
            ) {
                first.fill(0.0);
                second.fill(0.0);
            }
        }
    }

    /// The parameters and their Adam moments at once (the optimiser's step).
    pub fn params_and_moments_mut(&mut self) -> (&mut Gaussians, &mut OptimiserMoments) {
        (&mut self.params, &mut self.moments)
    }

    pub fn origin(&self) -> &[GaussianOrigin] {
        &self.origin
    }

    /// Appends Gaussians (their `motion_prob` field is the initial M, one per Gaussian, each in
    /// [0, 1]) with zero moments and statistics. Nothing is changed on error.
    pub fn extend(&mut self, mut new: Gaussians, origin: &[GaussianOrigin]) -> CoreResult<()> {
        let n = new.len();
        if new.motion_prob.len() != n || origin.len() != n {
            return Err(CoreError::Shape {
                what: "GaussianMap::extend motion_prob / origin".into(),
                expected: n.to_string(),
                got: format!("{} / {}", new.motion_prob.len(), origin.len()),
            });
        }
        if let Some(coeffs) = new.sh.len().checked_div(n) {
            if coeffs != self.sh_coeffs || new.sh.len() != n * coeffs {
                return Err(CoreError::Shape {
                    what: "GaussianMap::extend sh".into(),
                    expected: format!("{} coefficients per Gaussian", self.sh_coeffs),
                    got: format!("{} values for {n} Gaussians", new.sh.len()),
                });
            }
        }
        new.validate()?;
        self.check_aligned()?;
        let initial = std::mem::take(&mut new.motion_prob);
        let total = self.len() + n;
        self.mp.extend(n, 0.0)?;
        let start = self.mp.motion_prob.len() - n;
        self.mp.motion_prob[start..].copy_from_slice(&initial);
        self.params.means.extend_from_slice(&new.means);
        self.params.log_scales.extend_from_slice(&new.log_scales);
        self.params.quats.extend_from_slice(&new.quats);
        self.params
            .opacity_logits
            .extend_from_slice(&new.opacity_logits);
        self.params.sh.extend_from_slice(&new.sh);
        for m in self.moments.groups_mut() {
            m.resize(total);
        }
        self.densify.grad_accum.resize(total, 0.0);
        self.densify.views.resize(total, 0);
        self.densify.max_radius.resize(total, 0.0);
        self.densify.contribution.resize(total, NEW_CONTRIBUTION);
        self.densify.free_space_views.resize(total, 0);
        self.densify.recovered_views.resize(total, 0);
        self.origin.extend_from_slice(origin);
        Ok(())
    }

    /// Reserves room for `additional` more Gaussians, growing geometrically (as `Vec` does)
    /// but never past `budget`, so a map at its budget holds the budget's memory and no more.
    fn reserve_within(&mut self, additional: usize, budget: usize) {
        let len = self.len();
        let need = len + additional;
        if need <= self.params.means.capacity() {
            return;
        }
        let target = need.max((2 * len).min(budget));
        let c = self.sh_coeffs;
        let p = &mut self.params;
        reserve_to(&mut p.means, target);
        reserve_to(&mut p.log_scales, target);
        reserve_to(&mut p.quats, target);
        reserve_to(&mut p.opacity_logits, target);
        reserve_to(&mut p.sh, target * c);
        let mp = &mut self.mp;
        reserve_to(&mut mp.motion_prob, target);
        reserve_to(&mut mp.last_observation, target);
        reserve_to(&mut mp.last_observed_keyframe, target);
        reserve_to(&mut mp.uncertainty, target);
        reserve_to(&mut mp.alpha, target);
        reserve_to(&mut mp.dynamic, target);
        reserve_to(&mut mp.visible_prev, target);
        for m in self.moments.groups_mut() {
            let w = m.width;
            reserve_to(&mut m.first, target * w);
            reserve_to(&mut m.second, target * w);
        }
        let d = &mut self.densify;
        reserve_to(&mut d.grad_accum, target);
        reserve_to(&mut d.views, target);
        reserve_to(&mut d.max_radius, target);
        reserve_to(&mut d.contribution, target);
        reserve_to(&mut d.free_space_views, target);
        reserve_to(&mut d.recovered_views, target);
        reserve_to(&mut self.origin, target);
    }

    /// Inserts `new` (as [`Self::extend`]) without exceeding `budget` Gaussians: past it, each
    /// new Gaussian takes the slot of the least-contributing existing one (MCMC-style
    /// relocation; `protected` slots are never taken). When more arrive than the budget can
    /// hold, an even subsample of them is kept. Every index holder must drop its references to
    /// [`Insertion::replaced`] ([`super::SlamMap::insert_gaussians`] does it for map points).
    pub fn insert(
        &mut self,
        mut new: Gaussians,
        origin: &[GaussianOrigin],
        budget: usize,
        protected: &[bool],
    ) -> CoreResult<Insertion> {
        let n = new.len();
        if origin.len() != n || new.motion_prob.len() != n {
            return Err(CoreError::Shape {
                what: "GaussianMap::insert motion_prob / origin".into(),
                expected: n.to_string(),
                got: format!("{} / {}", new.motion_prob.len(), origin.len()),
            });
        }
        self.check_aligned()?;
        let existing = self.len();
        let room = budget.saturating_sub(existing);
        self.reserve_within(n.min(room), budget);
        if n <= room {
            self.extend(new, origin)?;
            return Ok(Insertion {
                slots: (existing..existing + n).map(|i| i as u32).collect(),
                replaced: Vec::new(),
            });
        }
        // Candidates to give up their slot: least contribution first, never a protected one.
        let mut victims: Vec<usize> = (0..existing)
            .filter(|&i| !protected.get(i).copied().unwrap_or(false))
            .collect();
        victims.sort_by(|&a, &b| {
            self.densify.contribution[a]
                .total_cmp(&self.densify.contribution[b])
                .then(a.cmp(&b))
        });
        let capacity = room + victims.len();
        let mut origin = origin.to_vec();
        if n > capacity {
            let keep: Vec<usize> = (0..capacity).map(|k| k * n / capacity).collect();
            new = select(&new, &keep, self.sh_coeffs);
            origin = keep.iter().map(|&k| origin[k]).collect();
        }
        new.validate()?;
        let n = new.len();
        let appended = n.min(room);
        let mut slots: Vec<u32> = (existing..existing + appended).map(|i| i as u32).collect();
        let replaced: Vec<u32> = victims[..n - appended].iter().map(|&i| i as u32).collect();
        slots.extend_from_slice(&replaced);
        let tail: Vec<usize> = (0..appended).collect();
        self.extend(select(&new, &tail, self.sh_coeffs), &origin[..appended])?;
        let c = self.sh_coeffs;
        for (k, &slot) in replaced.iter().enumerate() {
            let src = appended + k;
            let i = slot as usize;
            self.params.means[i] = new.means[src];
            self.params.log_scales[i] = new.log_scales[src];
            self.params.quats[i] = new.quats[src];
            self.params.opacity_logits[i] = new.opacity_logits[src];
            self.params.sh[i * c..(i + 1) * c].copy_from_slice(&new.sh[src * c..(src + 1) * c]);
            let mp = &mut self.mp;
            mp.motion_prob[i] = new.motion_prob[src];
            mp.last_observation[i] = f32::NAN;
            mp.last_observed_keyframe[i] = u32::MAX;
            mp.uncertainty[i] = 0.0;
            mp.alpha[i] = 0.0;
            mp.dynamic[i] = false;
            mp.visible_prev[i] = false;
            self.reset_moments(i);
            self.densify.grad_accum[i] = 0.0;
            self.densify.views[i] = 0;
            self.densify.max_radius[i] = 0.0;
            self.densify.contribution[i] = NEW_CONTRIBUTION;
            self.densify.free_space_views[i] = 0;
            self.densify.recovered_views[i] = 0;
            self.origin[i] = origin[src];
        }
        Ok(Insertion { slots, replaced })
    }

    /// Errors when a caller changed an array's length through the `*_mut` accessors (the
    /// per-Gaussian arrays must stay aligned for `retain` / `reorder` / `extend`).
    fn check_aligned(&self) -> CoreResult<()> {
        let n = self.len();
        let c = self.sh_coeffs;
        let p = &self.params;
        let m = &self.moments;
        let d = &self.densify;
        let lengths = [
            ("log_scales", p.log_scales.len(), n),
            ("quats", p.quats.len(), n),
            ("opacity_logits", p.opacity_logits.len(), n),
            ("sh", p.sh.len(), n * c),
            ("motion_prob", self.mp.len(), n),
            (
                "moments.means",
                m.means.first.len().max(m.means.second.len()),
                3 * n,
            ),
            (
                "moments.log_scales",
                m.log_scales.first.len().max(m.log_scales.second.len()),
                3 * n,
            ),
            (
                "moments.quats",
                m.quats.first.len().max(m.quats.second.len()),
                4 * n,
            ),
            (
                "moments.opacity_logits",
                m.opacity_logits
                    .first
                    .len()
                    .max(m.opacity_logits.second.len()),
                n,
            ),
            (
                "moments.sh",
                m.sh.first.len().max(m.sh.second.len()),
                3 * c * n,
            ),
            ("densify.grad_accum", d.grad_accum.len(), n),
            ("densify.views", d.views.len(), n),
            ("densify.max_radius", d.max_radius.len(), n),
            ("densify.contribution", d.contribution.len(), n),
            ("densify.free_space_views", d.free_space_views.len(), n),
            ("densify.recovered_views", d.recovered_views.len(), n),
            ("origin", self.origin.len(), n),
        ];
        for (what, got, expected) in lengths {
            if got != expected {
                return Err(CoreError::Shape {
                    what: format!("gaussian map {what}"),
                    expected: format!("{expected} values for {n} Gaussians"),
                    got: got.to_string(),
                });
            }
        }
        Ok(())
    }

    /// Keeps the Gaussians with `keep[i]` (order preserved); returns old → new indices
    /// (`None` for removed), which every index holder must apply
    /// ([`super::SlamMap::retain_gaussians`] does it for the map points' links).
    pub fn retain(&mut self, keep: &[bool]) -> CoreResult<Vec<Option<u32>>> {
        self.check_aligned()?;
        if keep.len() != self.len() {
            return Err(CoreError::Shape {
                what: "GaussianMap::retain mask".into(),
                expected: self.len().to_string(),
                got: keep.len().to_string(),
            });
        }
        // A selection is an order that skips the removed: one code path for every array.
        let kept: Vec<usize> = (0..keep.len()).filter(|&i| keep[i]).collect();
        self.apply_order(&kept);
        let mut next = 0u32;
        Ok(keep
            .iter()
            .map(|&k| {
                k.then(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect())
    }

    /// Heap bytes held (capacities): parameters, M state, moments, densification statistics
    /// and origins.
    pub fn heap_bytes(&self) -> usize {
        use super::vec_bytes;
        let p = &self.params;
        let params = vec_bytes(&p.means)
            + vec_bytes(&p.log_scales)
            + vec_bytes(&p.quats)
            + vec_bytes(&p.opacity_logits)
            + vec_bytes(&p.sh)
            + vec_bytes(&p.motion_prob);
        let m = &self.moments;
        let moments: usize = [&m.means, &m.log_scales, &m.quats, &m.opacity_logits, &m.sh]
            .iter()
            .map(|g| vec_bytes(&g.first) + vec_bytes(&g.second))
            .sum();
        let d = &self.densify;
        let densify = vec_bytes(&d.grad_accum)
            + vec_bytes(&d.views)
            + vec_bytes(&d.max_radius)
            + vec_bytes(&d.contribution)
            + vec_bytes(&d.free_space_views)
            + vec_bytes(&d.recovered_views);
        params + self.mp.heap_bytes() + moments + densify + vec_bytes(&self.origin)
    }

    /// Sorts storage by the Morton code of the means (ties by old index); returns the
    /// permutation, which every index holder must apply ([`super::SlamMap::reorder_gaussians`]
    /// does it for the map points' links).
    pub fn reorder(&mut self) -> CoreResult<Permutation> {
        self.check_aligned()?;
        let n = self.len();
        if n == 0 {
            return Ok(Permutation {
                old_to_new: Vec::new(),
            });
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for m in &self.params.means {
            for a in 0..3 {
                lo[a] = lo[a].min(m[a]);
                hi[a] = hi[a].max(m[a]);
            }
        }
        let mut keyed: Vec<(u64, usize)> = self
            .params
            .means
            .iter()
            .enumerate()
            .map(|(i, m)| (morton_code(*m, lo, hi), i))
            .collect();
        keyed.sort_unstable();
        let order: Vec<usize> = keyed.into_iter().map(|(_, i)| i).collect();
        self.apply_order(&order);
        Ok(Permutation::from_order(&order))
    }

    /// Puts Gaussian `order[k]` at position k in every array (`order` may also be an ascending
    /// selection: [`Self::retain`]).
    fn apply_order(&mut self, order: &[usize]) {
        let c = self.sh_coeffs;
        permute(&mut self.params.means, order, 1);
        permute(&mut self.params.log_scales, order, 1);
        permute(&mut self.params.quats, order, 1);
        permute(&mut self.params.opacity_logits, order, 1);
        permute(&mut self.params.sh, order, c);
        let mp = &mut self.mp;
        permute(&mut mp.motion_prob, order, 1);
        permute(&mut mp.last_observation, order, 1);
        permute(&mut mp.last_observed_keyframe, order, 1);
        permute(&mut mp.uncertainty, order, 1);
        permute(&mut mp.alpha, order, 1);
        permute(&mut mp.dynamic, order, 1);
        permute(&mut mp.visible_prev, order, 1);
        for m in self.moments.groups_mut() {
            let w = m.width;
            permute(&mut m.first, order, w);
            permute(&mut m.second, order, w);
        }
        permute(&mut self.densify.grad_accum, order, 1);
        permute(&mut self.densify.views, order, 1);
        permute(&mut self.densify.max_radius, order, 1);
        permute(&mut self.densify.contribution, order, 1);
        permute(&mut self.densify.free_space_views, order, 1);
        permute(&mut self.densify.recovered_views, order, 1);
        permute(&mut self.origin, order, 1);
    }

    /// Renders through `rasterizer` with M lent to the rasteriser's `motion_prob` slot.
    pub fn render(
        &mut self,
        rasterizer: &mut dyn Rasterizer,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<RenderOutput> {
        self.with_render_view(|g| rasterizer.forward(g, camera, options))
    }

    /// Runs `f` on the parameters with M in their `motion_prob` slot (moved, not copied).
    pub fn with_render_view<R>(&mut self, f: impl FnOnce(&Gaussians) -> R) -> R {
        self.params.motion_prob = std::mem::take(&mut self.mp.motion_prob);
        let out = f(&self.params);
        self.mp.motion_prob = std::mem::take(&mut self.params.motion_prob);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::CpuRasterizer;

    fn gaussians(n: usize, offset: f32) -> (Gaussians, Vec<GaussianOrigin>) {
        let mut g = Gaussians::default();
        let mut origin = Vec::new();
        for i in 0..n {
            let x = offset + i as f32 * 0.37 % 1.0;
            g.means.push([
                x,
                (i as f32 * 0.61) % 1.0 - 0.5,
                2.0 + (i as f32 * 0.13) % 1.0,
            ]);
            g.log_scales.push([-3.0 - i as f32 * 0.01; 3]);
            g.quats.push([1.0, 0.0, 0.0, 0.0]);
            g.opacity_logits.push(i as f32 * 0.1);
            g.sh.push([i as f32, 0.0, -(i as f32)]);
            g.motion_prob.push((i % 11) as f32 / 10.0);
            origin.push(GaussianOrigin {
                keyframe: i as u32,
                pixel: [i as u32, 0],
            });
        }
        (g, origin)
    }

    /// The tuple of every per-Gaussian value, to compare rows across reorderings.
    fn row(map: &GaussianMap, i: usize) -> String {
        let p = map.params();
        let mp = map.mp();
        format!(
            "{:?}{:?}{:?}{:?}{:?}|{}{:?}{}{}{}{}|{}{}{}{}{}|{:?}{}{}{:?}",
            p.means[i],
            p.log_scales[i],
            p.quats[i],
            p.opacity_logits[i],
            p.sh[i],
            mp.motion_prob[i],
            mp.last_observation[i],
            mp.last_observed_keyframe[i],
            mp.uncertainty[i],
            mp.alpha[i],
            mp.dynamic[i],
            map.moments().means.first[3 * i],
            map.moments().quats.second[4 * i + 3],
            map.moments().opacity_logits.first[i],
            map.moments().sh.second[3 * i + 1],
            map.moments().log_scales.first[3 * i + 2],
            map.origin()[i],
            map.densify_stats().grad_accum[i],
            map.densify_stats().views[i],
            map.densify_stats().max_radius[i],
        ) + &format!(
            "{} {}",
            map.densify_stats().free_space_views[i],
            map.densify_stats().recovered_views[i]
        )
    }

    #[test]
    fn memory_at_the_budget_stays_at_the_budget() {
        // Seed, carve a tenth, refill, reorder: over many rounds the heap never holds more
        // than a map created at exactly the budget.
        let budget = 1000;
        let mut full = GaussianMap::new(0).unwrap();
        let (g, o) = gaussians(budget, 0.0);
        full.extend(g, &o).unwrap();
        let at_budget = full.heap_bytes();
        let mut map = GaussianMap::new(0).unwrap();
        for round in 0..60 {
            let (g, o) = gaussians(97, round as f32);
            map.insert(g, &o, budget, &[]).unwrap();
            assert!(map.len() <= budget);
            let keep: Vec<bool> = (0..map.len()).map(|i| (i + round) % 10 != 0).collect();
            map.retain(&keep).unwrap();
            if round % 7 == 0 {
                map.reorder().unwrap();
            }
            assert!(
                map.heap_bytes() <= at_budget,
                "round {round}: {} > {at_budget} bytes",
                map.heap_bytes()
            );
        }
    }

    fn filled_map(n: usize) -> GaussianMap {
        let mut map = GaussianMap::new(0).unwrap();
        let (g, o) = gaussians(n, 0.0);
        map.extend(g, &o).unwrap();
        for i in 0..n {
            let f = i as f32;
            map.mp.last_observation[i] = f * 0.01;
            map.mp.last_observed_keyframe[i] = i as u32 * 3;
            map.mp.uncertainty[i] = f * 0.002;
            map.mp.alpha[i] = f * 0.003;
            map.mp.dynamic[i] = i % 3 == 0;
            map.moments.means.first[3 * i] = f;
            map.moments.quats.second[4 * i + 3] = -f;
            map.moments.opacity_logits.first[i] = f * 2.0;
            map.moments.sh.second[3 * i + 1] = f * 5.0;
            map.moments.log_scales.first[3 * i + 2] = f * 7.0;
            map.densify.grad_accum[i] = f * 0.5;
            map.densify.views[i] = i as u32;
            map.densify.max_radius[i] = f * 1.5;
        }
        map
    }

    #[test]
    fn reorder_keeps_every_array_aligned_and_sorts_by_morton() {
        let n = 257;
        let mut map = filled_map(n);
        let before: Vec<String> = (0..n).map(|i| row(&map, i)).collect();
        let perm = map.reorder().unwrap();
        for (old, &new) in perm.old_to_new.iter().enumerate() {
            assert_eq!(row(&map, new as usize), before[old]);
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for m in &map.params().means {
            for a in 0..3 {
                lo[a] = lo[a].min(m[a]);
                hi[a] = hi[a].max(m[a]);
            }
        }
        let codes: Vec<u64> = map
            .params()
            .means
            .iter()
            .map(|m| morton_code(*m, lo, hi))
            .collect();
        assert!(codes.windows(2).all(|w| w[0] <= w[1]));
        // A second reorder is the identity.
        let again = map.reorder().unwrap();
        assert!(again
            .old_to_new
            .iter()
            .enumerate()
            .all(|(i, &n)| i as u32 == n));
    }

    #[test]
    fn retain_and_extend_keep_arrays_aligned() {
        let n = 40;
        let mut map = filled_map(n);
        let before: Vec<String> = (0..n).map(|i| row(&map, i)).collect();
        let keep: Vec<bool> = (0..n).map(|i| i % 4 != 1).collect();
        let remap = map.retain(&keep).unwrap();
        assert_eq!(map.len(), 30);
        for (old, new) in remap.iter().enumerate() {
            match new {
                Some(new) => assert_eq!(row(&map, *new as usize), before[old]),
                None => assert_eq!(old % 4, 1),
            }
        }
        let (g, o) = gaussians(5, 3.0);
        map.extend(g, &o).unwrap();
        assert_eq!(map.len(), 35);
        assert_eq!(map.mp().len(), 35);
        assert_eq!(map.moments().sh.first.len(), 35 * 3);
        assert_eq!(map.motion_prob()[30..], [0.0, 0.1, 0.2, 0.3, 0.4]);
        assert!(map.retain(&[true]).is_err());
        let (mut bad, o) = gaussians(2, 0.0);
        bad.motion_prob[1] = 1.5;
        assert!(map.extend(bad, &o).is_err());
        assert_eq!(map.len(), 35, "a refused extend adds nothing");
    }

    #[test]
    fn reorder_and_retain_move_every_sh_coefficient_with_its_gaussian() {
        // Degree 2: 9 coefficients per Gaussian, SH moments 27 floats wide.
        let n = 50;
        let mut map = GaussianMap::new(2).unwrap();
        let (mut g, o) = gaussians(n, 0.0);
        g.sh = (0..n * 9).map(|k| [k as f32, -(k as f32), 0.5]).collect();
        map.extend(g, &o).unwrap();
        for (k, v) in map.moments.sh.first.iter_mut().enumerate() {
            *v = k as f32;
        }
        let perm = map.reorder().unwrap();
        for (old, &new) in perm.old_to_new.iter().enumerate() {
            let new = new as usize;
            for c in 0..9 {
                assert_eq!(map.params().sh[new * 9 + c][0], (old * 9 + c) as f32);
            }
            for j in 0..27 {
                assert_eq!(map.moments().sh.first[new * 27 + j], (old * 27 + j) as f32);
            }
        }
        let keep: Vec<bool> = (0..n).map(|i| i % 3 == 0).collect();
        let remap = map.retain(&keep).unwrap();
        assert_eq!(map.params().sh.len(), map.len() * 9);
        for (old, new) in remap.iter().enumerate() {
            if let Some(new) = new {
                let first = map.params().sh[*new as usize * 9][0] as usize;
                assert_eq!(first % 9, 0);
                assert!(keep[old]);
            }
        }
        // A caller that breaks the alignment gets an error, not a panic.
        map.densify_stats_mut().views.pop();
        assert!(map.reorder().is_err() && map.retain(&vec![true; map.len()]).is_err());
    }

    #[test]
    fn morton_code_interleaves_axes() {
        let lo = [0.0; 3];
        let hi = [1.0; 3];
        assert_eq!(morton_code([0.0; 3], lo, hi), 0);
        let x = morton_code([1.0, 0.0, 0.0], lo, hi);
        let y = morton_code([0.0, 1.0, 0.0], lo, hi);
        let z = morton_code([0.0, 0.0, 1.0], lo, hi);
        assert_eq!(x, 0x1249_2492_4924_9249);
        assert_eq!(y, x << 1);
        assert_eq!(z, x << 2);
        assert_eq!(x | y | z, (1u64 << 63) - 1);
    }

    #[test]
    fn render_sees_the_one_m_and_gives_it_back() {
        let mut map = GaussianMap::new(0).unwrap();
        let mut g = Gaussians::default();
        g.means.push([0.0, 0.0, 2.0]);
        g.log_scales.push([-1.0; 3]);
        g.quats.push([1.0, 0.0, 0.0, 0.0]);
        g.opacity_logits.push(3.0);
        g.sh.push([0.0; 3]);
        g.motion_prob.push(0.0);
        map.extend(
            g,
            &[GaussianOrigin {
                keyframe: 0,
                pixel: [0, 0],
            }],
        )
        .unwrap();
        let k =
            crate::geometry::camera::PinholeCamera::new(50.0, 50.0, 15.5, 15.5, 32, 32).unwrap();
        let cam = RenderCamera::new(k, crate::geometry::Pose::identity());
        let mut cpu = CpuRasterizer::new();
        let centre = 15 * 32 + 15;
        let out = map
            .render(&mut cpu, &cam, &RenderOptions::default())
            .unwrap();
        assert!((out.static_weight[centre] - 1.0).abs() < 1e-6);
        map.mp_mut().motion_prob[0] = 0.75;
        let out = map
            .render(&mut cpu, &cam, &RenderOptions::default())
            .unwrap();
        assert!((out.static_weight[centre] - 0.25).abs() < 1e-6);
        assert_eq!(map.motion_prob(), [0.75]);
        assert!(map.params().motion_prob.is_empty());
    }
}
