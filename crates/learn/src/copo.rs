//! Competitive policy optimisation for the one-shot zero-sum allocation game (CombSGPO, AAMAS
//! 2021, §4.3; Prajapat et al. 2020, "Competitive Policy Optimization", arXiv 2006.10611, the
//! one-shot estimator; Schäfer & Anandkumar 2019, competitive gradient descent).
//!
//! With per-sample score vectors `s_d,b = grad log pi_d(a_b)`, `s_a,b = grad log pi_a(e_b)` and
//! the defender's advantage `A_b`: `g_d = mean(A s_d)`, `g_a = mean(A s_a)`,
//! `D_da v = mean(A s_d (s_a . v))`, `D_ad v = mean(A s_a (s_d . v))`. The defender (maximiser)
//! solves `(I + alpha^2 D_da D_ad) x = g_d - alpha D_da g_a` and steps `dw_d = alpha x`; the
//! attacker (minimiser) solves `(I + alpha^2 D_ad D_da) y = g_a + alpha D_ad g_d` and steps
//! `dw_a = -alpha y`. The systems are solved by conjugate gradient (the matrices are
//! `I + alpha^2 D D^T`, symmetric positive definite), matrix-free; no second-order autograd.

/// Dense vectors as `f64`.
pub type Vector = Vec<f64>;

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// Conjugate gradient for SPD `A x = b` from `x0`. The residual starts as `b - A x0` (the
/// reference implementation started from `b`, which is wrong for a warm start).
pub fn conjugate_gradient(
    apply: &dyn Fn(&[f64]) -> Vector,
    b: &[f64],
    x0: &[f64],
    tol: f64,
    max_iter: usize,
) -> (Vector, usize) {
    let mut x = x0.to_vec();
    let ax = apply(&x);
    let mut r: Vector = b.iter().zip(&ax).map(|(bi, ai)| bi - ai).collect();
    let mut p = r.clone();
    let mut rr = dot(&r, &r);
    let b_norm = dot(b, b).sqrt().max(1e-300);
    for it in 0..max_iter {
        if rr.sqrt() <= tol * b_norm {
            return (x, it);
        }
        let ap = apply(&p);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            return (x, it);
        }
        let a = rr / pap;
        axpy(a, &p, &mut x);
        axpy(-a, &ap, &mut r);
        let rr_new = dot(&r, &r);
        let beta = rr_new / rr;
        for (pi, ri) in p.iter_mut().zip(&r) {
            *pi = ri + beta * *pi;
        }
        rr = rr_new;
    }
    (x, max_iter)
}

/// The game's first and mixed second derivatives, as the coPO update needs them.
pub trait Derivatives {
    fn g_d(&self) -> Vector;
    fn g_a(&self) -> Vector;
    /// `D_da v` for `v` of the attacker's dimension.
    fn d_da(&self, v: &[f64]) -> Vector;
    /// `D_ad v` for `v` of the defender's dimension.
    fn d_ad(&self, v: &[f64]) -> Vector;
}

/// The one-shot estimator from sampled pairs.
pub struct OneShot<'a> {
    pub s_d: &'a [Vector],
    pub s_a: &'a [Vector],
    pub advantage: &'a [f64],
}

impl OneShot<'_> {
    fn n(&self) -> f64 {
        self.advantage.len().max(1) as f64
    }
    fn mean_weighted(&self, s: &[Vector]) -> Vector {
        let mut out = vec![0.0; s.first().map_or(0, Vec::len)];
        for (sb, a) in s.iter().zip(self.advantage) {
            axpy(a / self.n(), sb, &mut out);
        }
        out
    }
}

/// Derivatives of a regularised game: `g_d + add_d` and `g_a + add_a`, the mixed terms
/// unchanged (a regulariser of one side's own policy, such as an entropy bonus, has no
/// cross term).
pub struct Regularised<'a> {
    pub inner: &'a dyn Derivatives,
    pub add_d: Vector,
    pub add_a: Vector,
}

impl Derivatives for Regularised<'_> {
    fn g_d(&self) -> Vector {
        let mut g = self.inner.g_d();
        axpy(1.0, &self.add_d, &mut g);
        g
    }
    fn g_a(&self) -> Vector {
        let mut g = self.inner.g_a();
        axpy(1.0, &self.add_a, &mut g);
        g
    }
    fn d_da(&self, v: &[f64]) -> Vector {
        self.inner.d_da(v)
    }
    fn d_ad(&self, v: &[f64]) -> Vector {
        self.inner.d_ad(v)
    }
}

impl Derivatives for OneShot<'_> {
    fn g_d(&self) -> Vector {
        self.mean_weighted(self.s_d)
    }
    fn g_a(&self) -> Vector {
        self.mean_weighted(self.s_a)
    }
    fn d_da(&self, v: &[f64]) -> Vector {
        let mut out = vec![0.0; self.s_d.first().map_or(0, Vec::len)];
        for ((sd, sa), a) in self.s_d.iter().zip(self.s_a).zip(self.advantage) {
            axpy(a * dot(sa, v) / self.n(), sd, &mut out);
        }
        out
    }
    fn d_ad(&self, v: &[f64]) -> Vector {
        let mut out = vec![0.0; self.s_a.first().map_or(0, Vec::len)];
        for ((sd, sa), a) in self.s_d.iter().zip(self.s_a).zip(self.advantage) {
            axpy(a * dot(sd, v) / self.n(), sa, &mut out);
        }
        out
    }
}

/// One coPO step: `(dw_d, dw_a, cg iterations)` with the defender's step `alpha_d` and the
/// attacker's `alpha_a` (equal: the paper's update). With two steps the local bilinear game's
/// Nash equilibrium is `(I + a_d a_a D_da D_ad) x = g_d - a_a D_da g_a`, `dw_d = a_d x`, and
/// `(I + a_a a_d D_ad D_da) y = g_a + a_d D_ad g_d`, `dw_a = -a_a y` (Schäfer & Anandkumar 2019).
/// `warm` optionally warm-starts CG.
pub fn copo_step(
    der: &dyn Derivatives,
    alpha_d: f64,
    alpha_a: f64,
    warm: Option<(&[f64], &[f64])>,
) -> (Vector, Vector, usize) {
    let (g_d, g_a) = (der.g_d(), der.g_a());
    let a2 = alpha_d * alpha_a;
    // Defender.
    let mut rhs_d = g_d.clone();
    axpy(-alpha_a, &der.d_da(&g_a), &mut rhs_d);
    let m_d = |v: &[f64]| {
        let mut out = v.to_vec();
        axpy(a2, &der.d_da(&der.d_ad(v)), &mut out);
        out
    };
    let zeros_d = vec![0.0; g_d.len()];
    let (x, it_d) = conjugate_gradient(&m_d, &rhs_d, warm.map_or(&zeros_d[..], |w| w.0), 1e-10, 200);
    // Attacker.
    let mut rhs_a = g_a.clone();
    axpy(alpha_d, &der.d_ad(&g_d), &mut rhs_a);
    let m_a = |v: &[f64]| {
        let mut out = v.to_vec();
        axpy(a2, &der.d_ad(&der.d_da(v)), &mut out);
        out
    };
    let zeros_a = vec![0.0; g_a.len()];
    let (y, it_a) = conjugate_gradient(&m_a, &rhs_a, warm.map_or(&zeros_a[..], |w| w.1), 1e-10, 200);
    let dd = x.iter().map(|v| alpha_d * v).collect();
    let da = y.iter().map(|v| -alpha_a * v).collect();
    (dd, da, it_d + it_a)
}

/// How much coPO's interaction term changes each side's step, `(alpha_a |D_da g_a| / |g_d|,
/// alpha_d |D_ad g_d| / |g_a|)`: near 0 coPO is PG; near 1 and above the correction dominates.
pub fn correction_ratios(der: &dyn Derivatives, alpha_d: f64, alpha_a: f64) -> (f64, f64) {
    let (g_d, g_a) = (der.g_d(), der.g_a());
    let n = |v: &[f64]| dot(v, v).sqrt();
    let ratio = |alpha: f64, num: f64, den: f64| if den > 0.0 { alpha * num / den } else { 0.0 };
    (ratio(alpha_a, n(&der.d_da(&g_a)), n(&g_d)), ratio(alpha_d, n(&der.d_ad(&g_d)), n(&g_a)))
}

/// Simultaneous gradient steps (what PG does): `dw_d = alpha_d g_d`, `dw_a = -alpha_a g_a`.
pub fn simultaneous_step(der: &dyn Derivatives, alpha_d: f64, alpha_a: f64) -> (Vector, Vector) {
    (der.g_d().iter().map(|g| alpha_d * g).collect(), der.g_a().iter().map(|g| -alpha_a * g).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gsg_core::rng::{Purpose, RngKey};

    /// `f(x, y) = x^T y` with exact derivatives: the defender maximises over x, the attacker
    /// minimises over y; the equilibrium is (0, 0).
    struct Bilinear {
        x: Vector,
        y: Vector,
    }
    impl Derivatives for Bilinear {
        fn g_d(&self) -> Vector {
            self.y.clone()
        }
        fn g_a(&self) -> Vector {
            self.x.clone()
        }
        fn d_da(&self, v: &[f64]) -> Vector {
            v.to_vec()
        }
        fn d_ad(&self, v: &[f64]) -> Vector {
            v.to_vec()
        }
    }

    fn norm(v: &[f64]) -> f64 {
        dot(v, v).sqrt()
    }

    #[test]
    fn cg_solves_spd_systems_with_warm_start() {
        // A = [[4, 1], [1, 3]], b = [1, 2]: x = [1/11, 7/11].
        let a = |v: &[f64]| vec![4.0 * v[0] + v[1], v[0] + 3.0 * v[1]];
        for x0 in [[0.0, 0.0], [5.0, -3.0], [0.09, 0.63]] {
            let (x, _) = conjugate_gradient(&a, &[1.0, 2.0], &x0, 1e-12, 50);
            assert!((x[0] - 1.0 / 11.0).abs() < 1e-9 && (x[1] - 7.0 / 11.0).abs() < 1e-9, "from {x0:?}: {x:?}");
        }
    }

    #[test]
    fn copo_converges_on_a_bilinear_game_where_simultaneous_gradients_spiral_out() {
        let alpha = 0.2;
        let mut g = Bilinear { x: vec![1.0, -0.5], y: vec![0.5, 1.0] };
        let start = norm(&g.x) + norm(&g.y);
        for _ in 0..300 {
            let (dx, dy, _) = copo_step(&g, alpha, alpha, None);
            axpy(1.0, &dx, &mut g.x);
            axpy(1.0, &dy, &mut g.y);
        }
        let end = norm(&g.x) + norm(&g.y);
        assert!(end < 1e-2 * start, "coPO: {start} -> {end}");

        let mut h = Bilinear { x: vec![1.0, -0.5], y: vec![0.5, 1.0] };
        for _ in 0..300 {
            let (dx, dy) = simultaneous_step(&h, alpha, alpha);
            axpy(1.0, &dx, &mut h.x);
            axpy(1.0, &dy, &mut h.y);
        }
        let sim = norm(&h.x) + norm(&h.y);
        assert!(sim > start, "simultaneous gradients: {start} -> {sim}");
    }

    /// Matching pennies in Gaussian form: each player draws an action from `N(mu, sigma^2)`,
    /// the defender's payoff is `x * y`. Only samples are available: the one-shot estimator
    /// with score vectors `(x - mu) / sigma^2`.
    fn gaussian_pennies(use_copo: bool) -> f64 {
        let (sigma, alpha, n) = (1.0f64, 0.3, 4000);
        let (mut mx, mut my) = (1.0f64, 1.0f64);
        for it in 0..150u64 {
            let mut s = RngKey::new(5, it, 0, None, Purpose::Custom(0)).stream();
            let mut normal = || {
                let (u1, u2) = (s.next_f64().max(1e-300), s.next_f64());
                (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
            };
            let (mut sd, mut sa, mut adv) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..n {
                let x = mx + sigma * normal();
                let y = my + sigma * normal();
                sd.push(vec![(x - mx) / (sigma * sigma)]);
                sa.push(vec![(y - my) / (sigma * sigma)]);
                adv.push(x * y);
            }
            let est = OneShot { s_d: &sd, s_a: &sa, advantage: &adv };
            let (dx, dy) = if use_copo {
                let (a, b, _) = copo_step(&est, alpha, alpha, None);
                (a, b)
            } else {
                simultaneous_step(&est, alpha, alpha)
            };
            mx += dx[0];
            my += dy[0];
        }
        (mx * mx + my * my).sqrt()
    }

    #[test]
    fn one_shot_copo_converges_on_gaussian_matching_pennies() {
        let copo = gaussian_pennies(true);
        let sim = gaussian_pennies(false);
        assert!(copo < 0.25, "coPO ended at distance {copo} from the equilibrium");
        assert!(sim > 2.0, "simultaneous gradients ended at {sim}");
    }

    #[test]
    fn two_step_sizes_solve_the_local_game_exactly() {
        // On f = x y (scalars) the two-step update is the Nash point of the regularised local
        // game: dx = a_d (y + dy), dy = -a_a (x + dx).
        let g = Bilinear { x: vec![0.7], y: vec![-0.4] };
        let (ad, aa) = (0.3, 1.2);
        let (dx, dy, _) = copo_step(&g, ad, aa, None);
        assert!((dx[0] - ad * (g.y[0] + dy[0])).abs() < 1e-9, "{dx:?} {dy:?}");
        assert!((dy[0] + aa * (g.x[0] + dx[0])).abs() < 1e-9, "{dx:?} {dy:?}");
    }

    #[test]
    fn correction_ratio_of_the_bilinear_game() {
        // D = I: the defender's ratio is alpha |x| / |y|, the attacker's alpha |y| / |x|.
        let g = Bilinear { x: vec![3.0, 4.0], y: vec![0.0, 1.0] };
        let (rd, ra) = correction_ratios(&g, 0.1, 0.1);
        assert!((rd - 0.1 * 5.0).abs() < 1e-12 && (ra - 0.1 / 5.0).abs() < 1e-12, "{rd} {ra}");
    }

    #[test]
    fn one_shot_estimator_matches_hand_computation() {
        let sd = vec![vec![1.0, 0.0], vec![0.0, 2.0]];
        let sa = vec![vec![3.0], vec![-1.0]];
        let adv = [2.0, 4.0];
        let e = OneShot { s_d: &sd, s_a: &sa, advantage: &adv };
        assert_eq!(e.g_d(), vec![1.0, 4.0]);
        assert_eq!(e.g_a(), vec![1.0]);
        // D_da v = mean(A s_d (s_a . v)) with v = [1]: (2*[1,0]*3 + 4*[0,2]*(-1)) / 2
        assert_eq!(e.d_da(&[1.0]), vec![3.0, -4.0]);
        // D_ad v with v = [1, 1]: (2*3*1 + 4*(-1)*2) / 2 = -1
        assert_eq!(e.d_ad(&[1.0, 1.0]), vec![-1.0]);
    }
}
