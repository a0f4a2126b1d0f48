//! Internal loads along the booms: axial force N, shear force V and bending moment M at sections
//! of every boom, at every output sample, by force summation on the free body beyond the
//! section; the pin forces of the joints and cylinder ends; and the loads the arm puts on the
//! chassis.
//!
//! A section at abscissa x of boom k cuts the arm in two. The part beyond it (boom k from x to
//! l_k, every boom outboard of k, the point masses on them, the platform) is in d'Alembert
//! balance with the section:
//!   S(x) = sum over that part of m (g_vec - R'') + the cylinder forces on its points,
//!   M(x) = sum of (R - R(x)) x (the same forces)             (z component, counterclockwise +),
//! where g_vec = (0, -g), the boom mass is distributed, rho_k ds, and the accelerations are those
//! of the floating-frame kinematics (docs/model.md) with z'' from the equations of motion at
//! the sample ([`crate::simulation::Results::zddot`]):
//!   R(s)   = B_k + s e_k + v(s) n_k,
//!   R''(s) = B_k'' + th_k'' (s n_k - v e_k) - th_k'^2 (s e_k + v n_k) - 2 th_k' v' e_k + v'' n_k,
//! v, v', v'' = sum_p phi_p(s) (q_p, q_p', q_p''). B_k and B_k'' (the base of boom k, the tip of
//! boom k-1) and the platform's motion come from the model's own kinematics. Then
//!   N = e_k . S (tension positive),  V = n_k . S,  M (in the sign of EI v'': a beam along +X
//!   sagging under -Y loads has M > 0), and dM/dx = -V.
//! A cylinder end at abscissa a loads every section with x <= a: a section at a point load
//! gives the values just inboard of it; the platform, at x = l of the last boom, loads the
//! section at its tip. A point mass is a section too: m (g - a) at its point, and -J psi'' of
//! its rotary inertia (psi the centre line's tangent angle there). The integral over each segment between two sections uses a Gauss rule,
//! condensed once into its mass moments (`Segment`), so point loads stay exact (the mode
//! series smooths them) and a sample costs O(sections n^2). Beside it, the bending moment of
//! the mode series, EI_k v''(x) = EI_k sum_p q_p phi_p''(x): the two agree where the modes have
//! converged, away from point loads.
//!
//! The joint at the base of boom k carries S(0) of boom k (the pin force) and M(0) plus the
//! moment of a joint spring and damper on boom k, which is the balance residual: 0 to rounding in `full` and `rigid`, whose accelerations are the exact
//! Lagrange equations of these kinematics. In `paper` the accelerations are the paper's
//! (kinetic energy frozen at q = 0, gravity on the rigid part), while the summation uses the
//! exact kinematics and gravity on every mass: the loads are those of the paper's motion, and
//! M(0) at the pins is of the order of what the paper leaves out. A cylinder pin carries |F_j|.
//!
//! The chassis receives the force S and moment M(0) of boom 1 at the turret pivot O and the
//! reaction -F_j u_j of every cylinder with an end on the ground (u_j the unit vector from its
//! base to its rod end): their resultant is the weight and the d'Alembert inertia of the whole
//! arm, which the stability check moves to the tipping lines.
//!
//! The static loads are the same sums at the first sample with z' = z'' = 0: gravity and the
//! cylinder forces at t = 0, the held arm when a run starts at rest in equilibrium.
//!
//! The evaluation is generic over the number type (`Scalar`): on f64 it is the reference, and the
//! [`LoadSampler`] traces the same code into a straight-line kernel of the model (inputs
//! z, z', z'' and the cylinder forces; outputs everything a sample reads) that runs as machine
//! code with the generic code's bits (`crate::dynamics::program`).

use crate::dynamics::kinematics::Jacobian;
use crate::dynamics::program::{self, Kernel, Pending, Rec, Refusal, TracedKernel};
use crate::dynamics::scalar::sum;
use crate::dynamics::size::Dynamic;
use crate::dynamics::{Scalar, Workspace};
use crate::model::{gauss_legendre, BoomSection, CylinderEnd, ModeValue, Model, TangentPoint};
use crate::simulation::Results;
use serde::Serialize;

/// Equally spaced sections per boom (ends included) before the attachment points are added.
pub const DEFAULT_SECTIONS: usize = 21;

/// Value, slope and curvature of mode `p` (0-based) of boom `boom` at abscissa `x` (m): the one
/// place where the loads read mode shapes.
pub(crate) fn mode_shape(model: &Model, boom: usize, p: usize, x: f64) -> ModeValue {
    model.mode_shape(boom, p, x)
}

/// Where a section is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Section {
    /// Boom number, from 1.
    pub boom: usize,
    /// Chord abscissa from the boom's base (m).
    pub abscissa: f64,
}

/// The loads at one section over time, one value per sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SectionLoads {
    /// Where.
    pub section: Section,
    /// Axial force N, tension positive (N).
    pub axial: Vec<f64>,
    /// Shear force V along the boom's normal n_k (N).
    pub shear: Vec<f64>,
    /// Bending moment M by force summation (N m).
    pub moment: Vec<f64>,
    /// Bending moment of the mode series, EI v'' (N m).
    pub modal_moment: Vec<f64>,
}

/// The pin at the base of one boom over time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointLoads {
    /// The boom whose base it is, from 1 (boom 1: the turret pivot O).
    pub boom: usize,
    /// Position of the pin, X and Y (m).
    pub position: [Vec<f64>; 2],
    /// Force carried, X and Y (N): the resultant S(0) of the loads on everything beyond it.
    pub force: [Vec<f64>; 2],
    /// Moment M(0) of those loads about the pin (N m): the balance residual (see the module).
    pub moment: Vec<f64>,
}

/// What the arm and its grounded cylinders put on the chassis over time.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ChassisLoads {
    /// Force on the chassis, X and Y (N).
    pub force: [Vec<f64>; 2],
    /// Its moment about the turret pivot O (N m, counterclockwise positive).
    pub moment: Vec<f64>,
}

/// Internal loads and pin forces of a run, sample by sample, with the static loads.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmLoads {
    /// Sample times (s).
    pub time: Vec<f64>,
    /// Every section, boom by boom from the base outwards.
    pub sections: Vec<SectionLoads>,
    /// The pin at the base of every boom.
    pub joints: Vec<JointLoads>,
    /// Cylinder forces on the arm (N), one series per cylinder: what each end pin carries.
    pub cylinder_forces: Vec<Vec<f64>>,
    /// Loads on the chassis.
    pub chassis: ChassisLoads,
    /// Position of the platform, X and Y (m).
    pub platform_position: [Vec<f64>; 2],
    /// Velocity of the platform, X and Y (m/s).
    pub platform_velocity: [Vec<f64>; 2],
    /// Elastic slope at the tip of the last boom, atan v'(l) (rad): the levelling error of a
    /// platform levelled to that boom's chord.
    pub tip_elastic_slope: Vec<f64>,
    /// Angle of the tangent at the tip of the last boom, th_N + atan v'(l) (rad).
    pub tip_tangent_angle: Vec<f64>,
    /// The static loads ([`LoadSampler::at_rest`] at the first sample), if there is one.
    pub at_rest: Option<SampleLoads>,
}

/// A point load's place on a boom: a cylinder end.
#[derive(Debug, Clone)]
struct PointLoad {
    cylinder: usize,
    /// +1 at the rod end (the force F u acts there), -1 at the base end.
    sign: f64,
    /// Index of the section at its abscissa.
    section: usize,
}

/// One boom laid out for the summation.
#[derive(Debug, Clone)]
struct BoomGrid {
    /// Section abscissae, increasing (m).
    abscissae: Vec<f64>,
    /// Mode values at each section.
    at_sections: Vec<Vec<ModeValue>>,
    /// Segment i, between sections i and i+1.
    segments: Vec<Segment>,
    loads: Vec<PointLoad>,
    /// The point masses on this boom: (index in `Arm::point_masses`, section).
    masses: Vec<(usize, usize)>,
}

/// The mass of one segment between two sections condensed into the moments of its Gauss rule,
/// so that its d'Alembert loads cost O(n^2) per sample for n modes instead of a sum over its
/// points: m0 = sum m, m1 = sum m s, m2 = sum m s^2, mu_p = sum m phi_p, nu_p = sum m s phi_p,
/// c_pq = sum m phi_p phi_q (m = rho_k times the Gauss weight).
#[derive(Debug, Clone)]
struct Segment {
    m0: f64,
    m1: f64,
    m2: f64,
    mu: Vec<f64>,
    nu: Vec<f64>,
    c: Vec<f64>,
}

/// The motion of a boom at a sample as the loads of its segments read it.
struct BoomMotion<'a, T> {
    /// g - B'' in the boom's frame, (e, n) components (m/s^2).
    relative_gravity: [T; 2],
    alpha: T,
    w: T,
    q: &'a [T],
    qd: &'a [T],
    qdd: &'a [T],
}

/// sum_p a_p b_p with constant a, summed as f64's `Sum` sums.
fn dot<T: Scalar>(a: &[f64], b: &[T]) -> T {
    sum(a.iter().zip(b).map(|(&x, &y)| y * x))
}

impl Segment {
    fn new(points: &[(f64, f64, Vec<f64>)]) -> Segment {
        let n = points.first().map_or(0, |p| p.2.len());
        let mut seg = Segment {
            m0: 0.0,
            m1: 0.0,
            m2: 0.0,
            mu: vec![0.0; n],
            nu: vec![0.0; n],
            c: vec![0.0; n * n],
        };
        for (s, m, phi) in points {
            seg.m0 += m;
            seg.m1 += m * s;
            seg.m2 += m * s * s;
            for p in 0..n {
                seg.mu[p] += m * phi[p];
                seg.nu[p] += m * s * phi[p];
                for r in 0..n {
                    seg.c[p * n + r] += m * phi[p] * phi[r];
                }
            }
        }
        seg
    }

    /// The d'Alembert force m (g - R'') of the segment, in the boom's frame (e, n components,
    /// N), and its moment (N m) about the section point R(x) = B + x e + v_x n: with
    /// sigma = s - x, delta = v - v_x and the module's R'',
    ///   f_e = m (G_e + alpha v + w^2 s + 2 w v'),  f_n = m (G_n - alpha s + w^2 v - v''),
    ///   M = sum (sigma f_n - delta f_e), G = g - B'',
    /// summed through the segment's moments.
    fn loads<T: Scalar>(&self, x: f64, v_x: T, b: &BoomMotion<'_, T>) -> ([T; 2], T) {
        let n = self.mu.len();
        let (v0, vd0, vdd0) = (
            dot(&self.mu, b.q),
            dot(&self.mu, b.qd),
            dot(&self.mu, b.qdd),
        );
        let (s1, s1dd) = (dot(&self.nu, b.q), dot(&self.nu, b.qdd));
        let (mut qcq, mut qcqd) = (T::zero(), T::zero());
        for p in 0..n {
            let row = &self.c[p * n..(p + 1) * n];
            qcq += b.q[p] * dot(row, b.q);
            qcqd += b.q[p] * dot(row, b.qd);
        }
        let [ge, gn] = b.relative_gravity;
        let (alpha, w2, w) = (b.alpha, b.w * b.w, b.w);
        let fe = ge * self.m0 + alpha * v0 + w2 * self.m1 + w * 2.0 * vd0;
        let fn_ = gn * self.m0 - alpha * self.m1 + w2 * v0 - vdd0;
        let sigma_fn = gn * (self.m1 - x * self.m0) - alpha * (self.m2 - x * self.m1)
            + w2 * (s1 - v0 * x)
            - (s1dd - vdd0 * x);
        let delta_fe = ge * (v0 - v_x * self.m0)
            + alpha * (qcq - v_x * v0)
            + w2 * (s1 - v_x * self.m1)
            + w * 2.0 * (qcqd - v_x * vd0);
        ([fe, fn_], sigma_fn - delta_fe)
    }
}

/// Section abscissae of a boom of length `length` (m): `count` equally spaced (ends included),
/// plus `extra`, sorted, points closer than 1e-9 m merged.
fn section_abscissae(length: f64, count: usize, extra: &[f64]) -> Vec<f64> {
    let n = count.max(2);
    let mut x: Vec<f64> = (0..n)
        .map(|i| length * i as f64 / (n - 1) as f64)
        .chain(extra.iter().copied())
        .collect();
    x.sort_by(f64::total_cmp);
    x.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    x
}

fn grids(model: &Model, count: usize) -> Vec<BoomGrid> {
    (0..model.boom_count())
        .map(|k| {
            let b = &model.booms[k];
            let mut extra = Vec::new();
            for c in &model.cylinders {
                for end in c.ends {
                    if let CylinderEnd::Boom { boom, abscissa, .. } = end {
                        if boom == k {
                            extra.push(abscissa);
                        }
                    }
                }
            }
            for pm in model.arm.point_masses.iter().filter(|pm| pm.boom == k) {
                extra.push(pm.abscissa);
            }
            let abscissae = section_abscissae(b.length, count, &extra);
            let section_at = |at: f64| {
                abscissae
                    .iter()
                    .position(|&x| (x - at).abs() < 1e-9)
                    .expect("every attachment and point mass is a section")
            };
            let values = |x: f64| -> Vec<ModeValue> {
                (0..b.modes).map(|p| mode_shape(model, k, p, x)).collect()
            };
            let at_sections = abscissae.iter().map(|&x| values(x)).collect();
            let rho = model.arm.booms[k].mass / b.length;
            // Each segment is at most l / (count - 1) long: a mode of order p turns by at most
            // p pi / (count - 1) over it, which 8 + p / 2 Gauss points integrate to rounding
            // (once, here: the samples read the segment's moments).
            let order = 8 + b.modes / 2;
            let segments = abscissae
                .windows(2)
                .map(|w| {
                    let points: Vec<(f64, f64, Vec<f64>)> = gauss_legendre(order, w[0], w[1])
                        .into_iter()
                        .map(|(s, weight)| {
                            let phi = values(s).iter().map(|m| m.value).collect();
                            (s, rho * weight, phi)
                        })
                        .collect();
                    Segment::new(&points)
                })
                .collect();
            let mut loads = Vec::new();
            for (j, c) in model.cylinders.iter().enumerate() {
                for (end, sign) in c.ends.iter().zip([-1.0, 1.0]) {
                    if let CylinderEnd::Boom { boom, abscissa, .. } = *end {
                        if boom == k {
                            let section = section_at(abscissa);
                            loads.push(PointLoad {
                                cylinder: j,
                                sign,
                                section,
                            });
                        }
                    }
                }
            }
            let masses = (model.arm.point_masses.iter().enumerate())
                .filter(|(_, pm)| pm.boom == k)
                .map(|(i, pm)| (i, section_at(pm.abscissa)))
                .collect();
            BoomGrid {
                abscissae,
                at_sections,
                segments,
                loads,
                masses,
            }
        })
        .collect()
}

fn cross<T: Scalar>(a: [T; 2], b: [T; 2]) -> T {
    a[0] * b[1] - a[1] * b[0]
}

/// a x b with a constant a.
fn cross_f64<T: Scalar>(a: [f64; 2], b: [T; 2]) -> T {
    b[1] * a[0] - b[0] * a[1]
}

/// The motion of one boom's frame at a sample.
#[derive(Debug, Clone, Copy)]
struct Frame<T> {
    e: [T; 2],
    n: [T; 2],
    w: T,
    alpha: T,
    base: [T; 2],
    base_acceleration: [T; 2],
}

impl<T: Scalar> Frame<T> {
    fn zero() -> Frame<T> {
        let z = T::zero();
        Frame {
            e: [z; 2],
            n: [z; 2],
            w: z,
            alpha: z,
            base: [z; 2],
            base_acceleration: [z; 2],
        }
    }
}

/// The loads of one state, written into reused buffers: generic over the number type so that
/// the same code is traced into a [`Kernel`] (see [`LoadSampler`]).
struct Evaluator<'a, T: Scalar> {
    model: &'a Model,
    grids: Vec<BoomGrid>,
    ws: Workspace<T>,
    jacobian: Vec<[T; 2]>,
    frames: Vec<Frame<T>>,
    /// [N, V, M, EI v''] of every section, in the order of [`ArmLoads::sections`].
    sections: Vec<[T; 4]>,
    /// (S_x, S_y, M(0)) at the base of every boom.
    joints: Vec<[T; 3]>,
    ends: Vec<[[T; 2]; 2]>,
    platform: ([T; 2], [T; 2], [T; 2]),
    /// The joint springs' moments on the boom behind each joint (N m), 0 without a spring.
    joint_moments: Vec<T>,
    /// Force and moment about O on the chassis (N, N m).
    chassis: ([T; 2], T),
}

/// Position, velocity and acceleration (m, m/s, m/s^2) of the tip of boom `boom` (the base of
/// the next one, or the platform) from the model's kinematics; frames of `ws` current.
fn tip_motion<T: Scalar>(
    model: &Model,
    boom: usize,
    z: &[T],
    zdot: &[T],
    zddot: &[T],
    ws: &Workspace<T>,
    jacobian: &mut [[T; 2]],
) -> ([T; 2], [T; 2], [T; 2]) {
    let b = &model.booms[boom];
    let m = model.point_motion(
        Dynamic(model.coordinates()),
        boom,
        b.length,
        b.tip_modes,
        z,
        zdot,
        ws,
        Jacobian::Exact,
        jacobian,
    );
    let mut a = m.bias_acceleration;
    for (w, &zdd) in jacobian.iter().zip(zddot) {
        a[0] += w[0] * zdd;
        a[1] += w[1] * zdd;
    }
    (m.position, m.velocity, a)
}

impl<'a, T: Scalar> Evaluator<'a, T> {
    fn new(model: &'a Model, grids: Vec<BoomGrid>) -> Evaluator<'a, T> {
        let sections = grids.iter().map(|g| g.abscissae.len()).sum();
        let zero = T::zero();
        Evaluator {
            model,
            ws: Workspace::for_scalar(model),
            jacobian: vec![[zero; 2]; model.coordinates()],
            frames: vec![Frame::zero(); model.boom_count()],
            sections: vec![[zero; 4]; sections],
            joints: vec![[zero; 3]; model.boom_count()],
            ends: vec![[[zero; 2]; 2]; model.cylinders.len()],
            platform: ([zero; 2], [zero; 2], [zero; 2]),
            joint_moments: vec![zero; model.boom_count()],
            chassis: ([zero; 2], zero),
            grids,
        }
    }

    /// Deflection, its rate and acceleration at a point of boom `k` with mode values `phi`.
    fn deflection(
        &self,
        k: usize,
        phi: impl Iterator<Item = f64>,
        z: &[T],
        zdot: &[T],
        zddot: &[T],
    ) -> [T; 3] {
        let b = &self.model.booms[k];
        let mut v = [T::zero(); 3];
        for (p, ph) in phi.enumerate() {
            let i = b.mode_offset + p;
            v[0] += z[i] * ph;
            v[1] += zdot[i] * ph;
            v[2] += zddot[i] * ph;
        }
        v
    }

    /// Position and acceleration of the point at `s` of boom `k` with deflection `v` (see the
    /// module's R and R'').
    fn point(&self, k: usize, s: f64, v: [T; 3]) -> ([T; 2], [T; 2]) {
        let f = &self.frames[k];
        let (e, n) = (f.e, f.n);
        let mut r = [T::zero(); 2];
        let mut a = [T::zero(); 2];
        for i in 0..2 {
            r[i] = f.base[i] + e[i] * s + v[0] * n[i];
            a[i] = f.base_acceleration[i] + f.alpha * (n[i] * s - v[0] * e[i])
                - f.w * f.w * (e[i] * s + v[0] * n[i])
                - f.w * 2.0 * v[1] * e[i]
                + v[2] * n[i];
        }
        (r, a)
    }

    /// Evaluate every section, the pins and the chassis at (z, z', z'') with the cylinder
    /// forces `forces` (N).
    fn evaluate(&mut self, z: &[T], zdot: &[T], zddot: &[T], forces: &[T]) {
        let model = self.model;
        let nb = model.boom_count();
        let zero = T::zero();
        self.joint_moments.fill(zero);
        for (joint, _, _, tau) in model.joint_moments(z, zdot) {
            self.joint_moments[joint] = tau;
        }
        model.update_frames(z, zdot, &mut self.ws);
        let mut base = ([zero; 2], [zero; 2]);
        for k in 0..nb {
            let b = &model.booms[k];
            self.frames[k] = Frame {
                e: self.ws.e[k],
                n: self.ws.n[k],
                w: zdot[b.theta_index],
                alpha: zddot[b.theta_index],
                base: base.0,
                base_acceleration: base.1,
            };
            let (p, v, a) = tip_motion(model, k, z, zdot, zddot, &self.ws, &mut self.jacobian);
            base = (p, a);
            if k == nb - 1 {
                self.platform = (p, v, a);
            }
        }
        // Cylinder end positions: ground points, and boom points at their sections.
        for (j, c) in model.cylinders.iter().enumerate() {
            for (i, end) in c.ends.iter().enumerate() {
                if let CylinderEnd::Ground(p) = *end {
                    self.ends[j][i] = p.map(T::from);
                }
            }
        }
        for (k, grid) in self.grids.iter().enumerate() {
            for load in &grid.loads {
                let phi = grid.at_sections[load.section].iter().map(|m| m.value);
                let v = self.deflection(k, phi, z, zdot, zddot);
                let end = usize::from(load.sign > 0.0);
                self.ends[load.cylinder][end] = self.point(k, grid.abscissae[load.section], v).0;
            }
        }
        let cylinder_force = |j: usize, ends: &[[[T; 2]; 2]]| -> [T; 2] {
            let [a, b] = ends[j];
            let d = [b[0] - a[0], b[1] - a[1]];
            let l = Scalar::hypot(d[0], d[1]);
            [forces[j] * d[0] / l, forces[j] * d[1] / l]
        };
        let g = [0.0, -model.gravity];
        let relative_to_gravity = |a: [T; 2]| [T::from(g[0]) - a[0], T::from(g[1]) - a[1]];
        let mut offset = self.sections.len();
        // From the platform inwards: the resultant S and its moment M about `at`.
        let mut s = [zero; 2];
        let mut m = zero;
        let (mut at, _, a_p) = self.platform;
        let mp = model.arm.platform.mass;
        let d_p = relative_to_gravity(a_p);
        s[0] += d_p[0] * mp;
        s[1] += d_p[1] * mp;
        for k in (0..nb).rev() {
            let grid = &self.grids[k];
            let ns = grid.abscissae.len();
            offset -= ns;
            let b = &model.booms[k];
            let ei = b.bending_stiffness;
            let modes = b.mode_offset..b.mode_offset + b.modes;
            let frame = self.frames[k];
            let relative = relative_to_gravity(frame.base_acceleration);
            let motion = BoomMotion {
                relative_gravity: [
                    frame.e[0] * relative[0] + frame.e[1] * relative[1],
                    frame.n[0] * relative[0] + frame.n[1] * relative[1],
                ],
                alpha: frame.alpha,
                w: frame.w,
                q: &z[modes.clone()],
                qd: &zdot[modes.clone()],
                qdd: &zddot[modes],
            };
            for i in (0..ns).rev() {
                let x = grid.abscissae[i];
                let phi = grid.at_sections[i].iter().map(|m| m.value);
                let v = self.deflection(k, phi, z, zdot, zddot);
                let (r, _) = self.point(k, x, v);
                // Move the moment to this section, then add the segment beyond it.
                m += cross([at[0] - r[0], at[1] - r[1]], s);
                at = r;
                if i + 1 < ns {
                    let ([fe, fn_], moment) = grid.segments[i].loads(x, v[0], &motion);
                    s[0] += fe * frame.e[0] + fn_ * frame.n[0];
                    s[1] += fe * frame.e[1] + fn_ * frame.n[1];
                    m += moment;
                }
                for load in grid.loads.iter().filter(|l| l.section == i) {
                    let f = cylinder_force(load.cylinder, &self.ends);
                    let end = self.ends[load.cylinder][usize::from(load.sign > 0.0)];
                    let f = [f[0] * load.sign, f[1] * load.sign];
                    s[0] += f[0];
                    s[1] += f[1];
                    m += cross([end[0] - r[0], end[1] - r[1]], f);
                }
                for &(index, _) in grid.masses.iter().filter(|(_, at)| *at == i) {
                    // A point mass at the section: d'Alembert force m (g - a) through the
                    // section's point, and the moment -J psi'' of its rotary inertia.
                    let pm = &model.arm.point_masses[index];
                    let (_, a) = self.point(k, x, v);
                    let d = relative_to_gravity(a);
                    s[0] += d[0] * pm.mass;
                    s[1] += d[1] * pm.mass;
                    if pm.inertia > 0.0 {
                        let tangent = TangentPoint {
                            boom: k,
                            slopes: grid.at_sections[i].iter().map(|m| m.slope).collect(),
                        };
                        let t = model.tangent(&tangent, z, zdot);
                        let q = &zddot[b.mode_offset..b.mode_offset + b.modes];
                        let bending = dot(&tangent.slopes, q);
                        let psi_ddot = zddot[b.theta_index] + t.weight * bending + t.bias;
                        m -= psi_ddot * pm.inertia;
                    }
                }
                let f = &self.frames[k];
                let curvature = sum(grid.at_sections[i]
                    .iter()
                    .enumerate()
                    .map(|(p, mv)| z[model.booms[k].mode_offset + p] * mv.curvature));
                self.sections[offset + i] = [
                    f.e[0] * s[0] + f.e[1] * s[1],
                    f.n[0] * s[0] + f.n[1] * s[1],
                    m,
                    curvature * ei,
                ];
            }
            // The joint spring's moment on boom k balances M(0) at a sprung pin.
            let spring = self.joint_moments.get(k).copied().unwrap_or(zero);
            self.joints[k] = [s[0], s[1], m + spring];
        }
        self.chassis = self.chassis_loads(forces);
    }

    /// Force and moment about O on the chassis (N, N m) after the sections and pins of
    /// [`Evaluator::evaluate`].
    fn chassis_loads(&self, forces: &[T]) -> ([T; 2], T) {
        let [sx, sy, m0] = self.joints[0];
        let (mut f, mut m) = ([sx, sy], m0);
        for (j, c) in self.model.cylinders.iter().enumerate() {
            for (i, end) in c.ends.iter().enumerate() {
                if let CylinderEnd::Ground(p) = *end {
                    let [a, b] = self.ends[j];
                    let d = [b[0] - a[0], b[1] - a[1]];
                    let l = Scalar::hypot(d[0], d[1]);
                    // The cylinder pushes its base end away from the rod end with F.
                    let sign = if i == 0 { -1.0 } else { 1.0 };
                    let r = [forces[j] * sign * d[0] / l, forces[j] * sign * d[1] / l];
                    f[0] += r[0];
                    f[1] += r[1];
                    m += cross_f64(p, r);
                }
            }
        }
        (f, m)
    }

    /// [`Evaluator::evaluate`] at the kernel's inputs: z, z', z'' and the cylinder forces in
    /// one slice.
    fn evaluate_inputs(&mut self, inputs: &[T]) {
        let nz = self.model.coordinates();
        let (z, rest) = inputs.split_at(nz);
        let (zdot, rest) = rest.split_at(nz);
        let (zddot, forces) = rest.split_at(nz);
        self.evaluate(z, zdot, zddot, forces);
    }

    /// What a sample reads after [`Evaluator::evaluate`], in one list: the sections' [N, V,
    /// M, EI v''], every pin's (S_x, S_y, M(0)) and position, the platform's position and
    /// velocity, the chassis force and moment. The outputs of the loads' [`Kernel`].
    fn outputs(&self) -> Vec<T> {
        let mut out = Vec::new();
        self.outputs_into(&mut out);
        out
    }

    /// [`Evaluator::outputs`] into `out` (cleared first), reusing its memory.
    fn outputs_into(&self, out: &mut Vec<T>) {
        out.clear();
        out.extend(self.sections.iter().flatten());
        out.extend(self.joints.iter().flatten());
        out.extend(self.frames.iter().flat_map(|f| f.base));
        out.extend(self.platform.0.iter().chain(&self.platform.1));
        out.extend(self.chassis.0.iter().chain([&self.chassis.1]));
    }
}

/// The pin at the base of one boom at one sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct JointSample {
    /// Position of the pin (m).
    pub position: [f64; 2],
    /// Force it carries, S(0) of its boom (N).
    pub force: [f64; 2],
    /// The moment M(0) about it, the balance residual (N m).
    pub moment: f64,
}

/// Everything the loads give at one sample.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SampleLoads {
    /// Time (s).
    pub time: f64,
    /// [N, V, M, EI v''] (N, N, N m, N m) of every section, in the order of
    /// [`LoadSampler::sections`].
    pub sections: Vec<[f64; 4]>,
    /// The pin at the base of every boom.
    pub joints: Vec<JointSample>,
    /// Cylinder forces on the arm (N): what each end pin carries.
    pub cylinder_forces: Vec<f64>,
    /// Force on the chassis (N).
    pub chassis_force: [f64; 2],
    /// Its moment about the turret pivot O (N m).
    pub chassis_moment: f64,
    /// Platform position (m).
    pub platform_position: [f64; 2],
    /// Platform velocity (m/s).
    pub platform_velocity: [f64; 2],
    /// Elastic slope at the tip of the last boom, atan v'(l) (rad).
    pub tip_elastic_slope: f64,
    /// Angle of the tangent at the tip of the last boom, th_N + atan v'(l) (rad).
    pub tip_tangent_angle: f64,
}

/// Evaluates the loads of the samples of a run one at a time, without storing them: the
/// envelope, the checks and loads.csv each pass over the samples with one sampler.
///
/// The evaluation is also traced into a kernel (the loads' straight-line program, with the
/// model's data folded in) at the first sample with a finite state, and runs as machine code
/// once that is compiled: at once if this process has compiled a kernel of the same structure
/// before (the cases of a sweep after the first), else from the first sample after a thread of
/// its own has compiled it. The kernel gives the generic code's bits, checked at the traced
/// state before it is used, so only the time a sample takes depends on it; with programs off
/// (`BOOMDYN_RHS=generic`) every sample runs the generic code.
pub struct LoadSampler<'a> {
    ev: Evaluator<'a, f64>,
    sections: Vec<Section>,
    sample: SampleLoads,
    /// The kernel's inputs of the sample being evaluated: z, z', z'', the cylinder forces.
    values: Vec<f64>,
    /// The generic code's outputs, in the kernel's order ([`Evaluator::outputs`]).
    generic: Vec<f64>,
    kernel: LoadKernel,
    /// The next sample's inputs, whose loads the second lane of the kernel's last run left in
    /// its registers, while `ahead` (taken if that sample is asked for next, with these inputs).
    ahead_inputs: Vec<f64>,
    ahead: bool,
    /// Samples evaluated by the kernel.
    #[cfg(test)]
    kernel_samples: usize,
}

/// Where the loads' kernel of a sampler stands.
enum LoadKernel {
    /// Not traced yet.
    Untraced,
    /// Being compiled aside; the inputs it was traced at, for the check.
    Compiling(Pending<Kernel>, Vec<f64>),
    /// Running, with its registers.
    Ready(Kernel, Vec<f64>),
    /// No kernel: programs are off, or the loads have none ([`Refusal`]).
    Generic,
}

impl<'a> LoadSampler<'a> {
    /// A sampler of the runs of `model` with `count` equally spaced sections per boom (ends
    /// included) plus every attachment point.
    pub fn new(model: &'a Model, count: usize) -> LoadSampler<'a> {
        let ev = Evaluator::new(model, grids(model, count));
        let sections: Vec<Section> = ev
            .grids
            .iter()
            .enumerate()
            .flat_map(|(k, g)| {
                g.abscissae.iter().map(move |&x| Section {
                    boom: k + 1,
                    abscissa: x,
                })
            })
            .collect();
        let kernel = if program::enabled() {
            LoadKernel::Untraced
        } else {
            LoadKernel::Generic
        };
        let sample = SampleLoads {
            sections: vec![[0.0; 4]; sections.len()],
            joints: vec![JointSample::default(); model.boom_count()],
            cylinder_forces: vec![0.0; model.cylinders.len()],
            ..SampleLoads::default()
        };
        LoadSampler {
            ev,
            sections,
            sample,
            values: Vec::new(),
            generic: Vec::new(),
            kernel,
            ahead_inputs: Vec::new(),
            ahead: false,
            #[cfg(test)]
            kernel_samples: 0,
        }
    }

    /// A sampler that never traces: the generic code at every sample.
    #[cfg(test)]
    pub(crate) fn generic(model: &'a Model, count: usize) -> LoadSampler<'a> {
        LoadSampler {
            kernel: LoadKernel::Generic,
            ..LoadSampler::new(model, count)
        }
    }

    /// Whether the kernel runs, the number of samples it has evaluated, and its operations.
    #[cfg(test)]
    pub(crate) fn kernel_state(&self) -> (bool, usize, usize) {
        match &self.kernel {
            LoadKernel::Ready(kernel, _) => (true, self.kernel_samples, kernel.operations()),
            _ => (false, self.kernel_samples, 0),
        }
    }

    /// The sections, boom by boom from the base outwards.
    pub fn sections(&self) -> &[Section] {
        &self.sections
    }

    /// The loads of sample `i` of `results` (a run of this sampler's model); NaN where the
    /// accelerations of the sample failed.
    pub fn sample(&mut self, results: &Results, i: usize) -> &SampleLoads {
        self.evaluate(results, i, false)
    }

    /// The static loads of sample `i`: the same sums with z' = z'' = 0 (gravity and the
    /// cylinder forces of that sample).
    pub fn at_rest(&mut self, results: &Results, i: usize) -> &SampleLoads {
        self.evaluate(results, i, true)
    }

    /// z, z', z'' and the cylinder forces of sample `i` of `results` (z' = z'' = 0 at
    /// rest) into `values`: the kernel's inputs, in its slots.
    fn inputs_of(&self, results: &Results, i: usize, rest: bool, values: &mut Vec<f64>) {
        values.clear();
        results.extend_z(i, values);
        if rest {
            let nz = values.len();
            values.resize(3 * nz, 0.0);
        } else {
            results.extend_zdot(i, values);
            results.extend_zddot(i, values);
        }
        values.extend(results.cylinders.iter().map(|c| c.force[i]));
    }

    /// Trace the loads at the inputs `values` for two lanes.
    fn trace(&self, values: &[f64]) -> Result<Result<Kernel, TracedKernel>, Refusal> {
        let model = self.ev.model;
        let grids = self.ev.grids.clone();
        Kernel::trace(values, 2, move |v: &[Rec]| {
            let mut ev = Evaluator::<Rec>::new(model, grids);
            ev.evaluate_inputs(v);
            Some(ev.outputs())
        })
    }

    /// The kernel's state once it is compiled: running if it agrees with the generic code at
    /// `values`, else none.
    fn checked_state(&mut self, kernel: Kernel, values: &[f64]) -> LoadKernel {
        match self.checked(&kernel, values) {
            Some(registers) => LoadKernel::Ready(kernel, registers),
            None => LoadKernel::Generic,
        }
    }

    /// The kernel against the generic code at `values` in every lane, bit for bit: its
    /// registers if it agrees.
    fn checked(&mut self, kernel: &Kernel, values: &[f64]) -> Option<Vec<f64>> {
        let lanes = kernel.lanes();
        let mut registers = kernel.registers();
        for (k, &v) in values.iter().enumerate() {
            registers[lanes * k..][..lanes].fill(v);
        }
        let ran = kernel.run(&mut registers);
        self.ev.evaluate_inputs(values);
        let generic = self.ev.outputs();
        let out = kernel.outputs(&registers);
        let same = ran
            && out.len() == lanes * generic.len()
            && (0..lanes).all(|lane| {
                (out.iter().skip(lane).step_by(lanes))
                    .zip(&generic)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            });
        same.then_some(registers)
    }

    /// Evaluate the loads of sample `i` (inputs `values`) through the kernel if it runs
    /// there, its second lane on the next sample, into the sample; false if the generic code
    /// has to.
    fn through_kernel(&mut self, results: &Results, i: usize, rest: bool, values: &[f64]) -> bool {
        if let LoadKernel::Untraced = self.kernel {
            if values.iter().all(|v| v.is_finite()) {
                self.kernel = match self.trace(values) {
                    Ok(Ok(kernel)) => self.checked_state(kernel, values),
                    Ok(Err(traced)) => {
                        LoadKernel::Compiling(program::aside(|| traced.compile()), values.to_vec())
                    }
                    Err(_) => LoadKernel::Generic,
                };
            }
        }
        if let LoadKernel::Compiling(pending, traced_at) = &self.kernel {
            let Some(compiled) = pending.get().cloned() else {
                return false;
            };
            let traced_at = traced_at.clone();
            self.kernel = match compiled {
                Ok(kernel) => self.checked_state(kernel, &traced_at),
                Err(_) => LoadKernel::Generic,
            };
        }
        if !matches!(self.kernel, LoadKernel::Ready(..)) {
            return false;
        }
        // The second lane of the last run computed this sample already.
        let same = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        if std::mem::take(&mut self.ahead) && same(&self.ahead_inputs, values) {
            let LoadKernel::Ready(kernel, registers) = &self.kernel else {
                return false;
            };
            self.sample.set_outputs(kernel.outputs(registers), 2, 1);
            self.count_kernel_sample();
            return true;
        }
        // The next sample in the second lane: the one a pass over the samples asks for next.
        let next = i + 1 < results.len();
        if next {
            let mut ahead = std::mem::take(&mut self.ahead_inputs);
            self.inputs_of(results, i + 1, rest, &mut ahead);
            self.ahead_inputs = ahead;
        }
        let LoadKernel::Ready(kernel, registers) = &mut self.kernel else {
            return false;
        };
        let lanes = kernel.lanes();
        for (k, &v) in values.iter().enumerate() {
            registers[lanes * k] = v;
            if lanes == 2 {
                registers[lanes * k + 1] = if next { self.ahead_inputs[k] } else { v };
            }
        }
        if !kernel.run(registers) {
            return false;
        }
        self.sample.set_outputs(kernel.outputs(registers), lanes, 0);
        self.ahead = next && lanes == 2;
        self.count_kernel_sample();
        true
    }

    #[inline]
    fn count_kernel_sample(&mut self) {
        #[cfg(test)]
        {
            self.kernel_samples += 1;
        }
    }

    fn evaluate(&mut self, results: &Results, i: usize, rest: bool) -> &SampleLoads {
        let model = self.ev.model;
        let nz = model.coordinates();
        let mut values = std::mem::take(&mut self.values);
        self.inputs_of(results, i, rest, &mut values);
        if !self.through_kernel(results, i, rest, &values) {
            self.ev.evaluate_inputs(&values);
            self.ev.outputs_into(&mut self.generic);
            self.sample.set_outputs(&self.generic, 1, 0);
        }
        let s = &mut self.sample;
        s.cylinder_forces.copy_from_slice(&values[3 * nz..]);
        let z = &values[..nz];
        let last = model.boom_count() - 1;
        let b = &model.booms[last];
        let tip = self.ev.grids[last]
            .at_sections
            .last()
            .expect("a boom has sections");
        let slope: f64 = tip
            .iter()
            .zip(&z[b.mode_offset..b.mode_offset + b.modes])
            .map(|(m, q)| m.slope * q)
            .sum::<f64>()
            .atan();
        s.time = results.time[i];
        s.tip_elastic_slope = slope;
        s.tip_tangent_angle = z[b.theta_index] + slope;
        self.values = values;
        &self.sample
    }
}

impl SampleLoads {
    /// Take the loads from `out`, the outputs of an evaluation in the order of
    /// [`Evaluator::outputs`], interleaved in `lanes` lanes, of lane `lane`; the sections,
    /// joints and cylinders already sized.
    fn set_outputs(&mut self, out: &[f64], lanes: usize, lane: usize) {
        match lanes {
            2 => self.set_lane::<2>(out, lane),
            _ => self.set_lane::<1>(out, lane),
        }
    }

    /// [`SampleLoads::set_outputs`] at a fixed number of lanes `L`: chunks of known length,
    /// without a bounds check per value.
    fn set_lane<const L: usize>(&mut self, out: &[f64], lane: usize) {
        let (ns, nj) = (self.sections.len(), self.joints.len());
        if lane >= L || out.len() < L * (4 * ns + 5 * nj + 7) {
            // Not an evaluation's outputs: nothing to take.
            self.fill_nan();
            return;
        }
        let (sections, rest) = out.split_at(L * 4 * ns);
        for (s, c) in self.sections.iter_mut().zip(sections.chunks_exact(4 * L)) {
            *s = [c[lane], c[L + lane], c[2 * L + lane], c[3 * L + lane]];
        }
        let (joints, rest) = rest.split_at(L * 3 * nj);
        for (j, c) in self.joints.iter_mut().zip(joints.chunks_exact(3 * L)) {
            j.force = [c[lane], c[L + lane]];
            j.moment = c[2 * L + lane];
        }
        let (bases, rest) = rest.split_at(L * 2 * nj);
        for (j, c) in self.joints.iter_mut().zip(bases.chunks_exact(2 * L)) {
            j.position = [c[lane], c[L + lane]];
        }
        let v = |k: usize| rest[L * k + lane];
        self.platform_position = [v(0), v(1)];
        self.platform_velocity = [v(2), v(3)];
        self.chassis_force = [v(4), v(5)];
        self.chassis_moment = v(6);
    }

    /// NaN in every output of [`SampleLoads::set_outputs`].
    fn fill_nan(&mut self) {
        let nan = f64::NAN;
        self.sections.fill([nan; 4]);
        self.joints.fill(JointSample {
            position: [nan; 2],
            force: [nan; 2],
            moment: nan,
        });
        self.platform_position = [nan; 2];
        self.platform_velocity = [nan; 2];
        self.chassis_force = [nan; 2];
        self.chassis_moment = nan;
    }
}

/// The internal loads of `results`, a run of `model`, at every sample, collected in memory
/// (for analyses that want the series; the run's envelope and loads.csv stream them instead),
/// with `count` equally spaced sections per boom (ends included) plus every attachment point.
/// A sample whose accelerations failed gets NaN.
pub fn arm_loads(model: &Model, results: &Results, count: usize) -> ArmLoads {
    let mut sampler = LoadSampler::new(model, count);
    let n = results.len();
    let series = || Vec::with_capacity(n);
    let mut sections: Vec<SectionLoads> = sampler
        .sections()
        .iter()
        .map(|&section| SectionLoads {
            section,
            axial: series(),
            shear: series(),
            moment: series(),
            modal_moment: series(),
        })
        .collect();
    let mut joints: Vec<JointLoads> = (0..model.boom_count())
        .map(|k| JointLoads {
            boom: k + 1,
            position: [series(), series()],
            force: [series(), series()],
            moment: series(),
        })
        .collect();
    let mut chassis = ChassisLoads {
        force: [series(), series()],
        moment: series(),
    };
    let mut platform_position = [series(), series()];
    let mut platform_velocity = [series(), series()];
    let (mut tip_elastic_slope, mut tip_tangent_angle) = (series(), series());
    for i in 0..n {
        let s = sampler.sample(results, i);
        for (out, v) in sections.iter_mut().zip(&s.sections) {
            out.axial.push(v[0]);
            out.shear.push(v[1]);
            out.moment.push(v[2]);
            out.modal_moment.push(v[3]);
        }
        for (out, j) in joints.iter_mut().zip(&s.joints) {
            for d in 0..2 {
                out.position[d].push(j.position[d]);
                out.force[d].push(j.force[d]);
            }
            out.moment.push(j.moment);
        }
        for d in 0..2 {
            chassis.force[d].push(s.chassis_force[d]);
            platform_position[d].push(s.platform_position[d]);
            platform_velocity[d].push(s.platform_velocity[d]);
        }
        chassis.moment.push(s.chassis_moment);
        tip_elastic_slope.push(s.tip_elastic_slope);
        tip_tangent_angle.push(s.tip_tangent_angle);
    }
    let at_rest = (n > 0).then(|| sampler.at_rest(results, 0).clone());
    ArmLoads {
        time: results.time.clone(),
        sections,
        joints,
        cylinder_forces: results.cylinders.iter().map(|c| c.force.clone()).collect(),
        chassis,
        platform_position,
        platform_velocity,
        tip_elastic_slope,
        tip_tangent_angle,
        at_rest,
    }
}

/// The largest value of a series over a run and when it occurred, against its static value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    /// Largest |value| over the run.
    pub value: f64,
    /// When (s).
    pub time_s: f64,
    /// The static value ([`LoadSampler::at_rest`] at the first sample).
    pub static_value: f64,
    /// value / static_value: the dynamic factor (NaN when the static value is 0).
    pub dynamic_factor: f64,
}

/// The largest |value| seen, when, and where (an index the caller gives).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tracker {
    pub(crate) value: f64,
    pub(crate) time: f64,
    pub(crate) at: usize,
}

impl Default for Tracker {
    fn default() -> Self {
        Tracker {
            value: f64::NAN,
            time: f64::NAN,
            at: 0,
        }
    }
}

impl Tracker {
    /// [`Tracker::see`] of each of `values` in turn, at places `first`, `first + 1`, ...: at
    /// once if none is larger than the largest so far.
    fn see_each(&mut self, values: impl Iterator<Item = f64> + Clone, t: f64, first: usize) {
        // Without a branch per value (`|`, not `||`): most samples change nothing.
        let larger = values
            .clone()
            .fold(false, |any, v| any | (v.abs() > self.value));
        if !self.value.is_nan() && !larger {
            return;
        }
        for (i, v) in values.enumerate() {
            self.see(v, t, first + i);
        }
    }

    /// [`Tracker::see`] of hypot(x, y), not computed where |x| + |y| (which hypot is within
    /// 1 ulp below) with a margin far wider than its roundings is below the largest so far.
    pub(crate) fn see_hypot(&mut self, x: f64, y: f64, t: f64, at: usize) {
        let sum = (x.abs() + y.abs()) * (1.0 + 1e-12) + f64::MIN_POSITIVE;
        if !self.value.is_nan() && sum < self.value {
            return;
        }
        self.see(x.hypot(y), t, at);
    }

    /// Keep |v| at time `t` and place `at` if it is the largest so far (NaN never is).
    pub(crate) fn see(&mut self, v: f64, t: f64, at: usize) {
        let v = v.abs();
        if v > self.value || self.value.is_nan() && v.is_finite() {
            *self = Tracker {
                value: v,
                time: t,
                at,
            };
        }
    }

    fn peak(&self, static_value: f64) -> Peak {
        Peak {
            value: self.value,
            time_s: self.time,
            static_value,
            dynamic_factor: if static_value != 0.0 {
                self.value / static_value
            } else {
                f64::NAN
            },
        }
    }
}

/// The load envelope of one boom.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoomEnvelope {
    /// Boom number, from 1.
    pub boom: usize,
    /// Largest |M| by force summation over sections and time (N m), against the largest static
    /// |M| of the boom.
    pub moment_n_m: Peak,
    /// Where along the boom the largest |M| occurs (m).
    pub moment_abscissa_m: f64,
    /// Largest |V| (N), against the largest static |V|.
    pub shear_n: Peak,
    /// Largest |N| (N), against the largest static |N|.
    pub axial_n: Peak,
    /// Largest |EI v''| of the mode series (N m), for comparison with `moment_n_m`.
    pub modal_moment_n_m: f64,
    /// Largest nominal stress |N| / A + |M| / W (Pa), when the boom has a `section`.
    pub stress_pa: Option<Peak>,
    /// Where the largest stress occurs (m), when the boom has a `section`.
    pub stress_abscissa_m: Option<f64>,
}

/// The largest force on one pin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PinEnvelope {
    /// "joint k" (the base of boom k) or "cylinder j" (both ends of cylinder j).
    pub pin: String,
    /// Largest |force| (N) against its static value.
    pub force_n: Peak,
}

/// The envelope of the internal loads of a run: what summary.json reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadEnvelope {
    /// Sections per boom (ends included) before the attachment points were added.
    pub sections_per_boom: usize,
    /// One entry per boom.
    pub booms: Vec<BoomEnvelope>,
    /// The joints, then the cylinder pins.
    pub pins: Vec<PinEnvelope>,
    /// Largest |M(0)| at any joint (N m): the balance residual of the force summation
    /// (0 to rounding in `full` and `rigid`; see the module).
    pub joint_moment_residual_n_m: f64,
}

/// Builds the [`LoadEnvelope`] sample by sample.
#[derive(Clone)]
pub(crate) struct EnvelopeBuilder {
    sections: Vec<Section>,
    /// The sections as runs of one boom: (boom index, range of sections).
    runs: Vec<(usize, std::ops::Range<usize>)>,
    count: usize,
    properties: Vec<Option<BoomSection>>,
    at_rest: SampleLoads,
    /// Per boom: M, V, N, stress (at = section index).
    booms: Vec<[Tracker; 4]>,
    modal: Vec<f64>,
    /// Joints, then cylinders.
    pins: Vec<Tracker>,
    residual: f64,
}

fn nominal(p: &BoomSection, n: f64, m: f64) -> f64 {
    n.abs() / p.area + m.abs() / p.section_modulus
}

/// A bound on [`nominal`] from the reciprocals (1/A, 1/W) without its divisions: the products
/// are within 3 roundings (1e-15 relative) of the quotients, or 1e-323 absolute below the
/// normal numbers, and the margin is far wider. NaN if the stress is NaN.
fn nominal_at_most(reciprocals: (f64, f64), n: f64, m: f64) -> f64 {
    (n.abs() * reciprocals.0 + m.abs() * reciprocals.1) * (1.0 + 1e-12) + f64::MIN_POSITIVE
}

impl EnvelopeBuilder {
    /// An envelope of the sections of `sampler` with the static loads `at_rest` and the boom
    /// cross sections `properties` (one per boom).
    pub(crate) fn new(
        sampler: &LoadSampler<'_>,
        count: usize,
        at_rest: SampleLoads,
        properties: &[Option<BoomSection>],
    ) -> EnvelopeBuilder {
        let nb = at_rest.joints.len();
        let sections = sampler.sections().to_vec();
        let mut runs: Vec<(usize, std::ops::Range<usize>)> = Vec::new();
        for (i, section) in sections.iter().enumerate() {
            match runs.last_mut() {
                Some((k, range)) if *k == section.boom - 1 => range.end = i + 1,
                _ => runs.push((section.boom - 1, i..i + 1)),
            }
        }
        EnvelopeBuilder {
            sections,
            runs,
            count,
            properties: (0..nb)
                .map(|k| properties.get(k).copied().flatten())
                .collect(),
            booms: vec![[Tracker::default(); 4]; nb],
            modal: vec![0.0; nb],
            pins: vec![Tracker::default(); nb + at_rest.cylinder_forces.len()],
            residual: 0.0,
            at_rest,
        }
    }

    /// Take in one sample.
    pub(crate) fn add(&mut self, s: &SampleLoads) {
        let t = s.time;
        for &(k, ref range) in &self.runs {
            let (start, values) = (range.start, &s.sections[range.clone()]);
            let b = &mut self.booms[k];
            b[0].see_each(values.iter().map(|v| v[2]), t, start);
            b[1].see_each(values.iter().map(|v| v[1]), t, start);
            b[2].see_each(values.iter().map(|v| v[0]), t, start);
            if let Some(p) = &self.properties[k] {
                let stress = &mut b[3];
                // The stresses' divisions only where one could be the largest so far.
                let reciprocals = (1.0 / p.area, 1.0 / p.section_modulus);
                let quiet = !stress.value.is_nan()
                    && values.iter().fold(true, |all, v| {
                        all & (nominal_at_most(reciprocals, v[0], v[2]) < stress.value)
                    });
                if !quiet {
                    for (i, v) in values.iter().enumerate() {
                        stress.see(nominal(p, v[0], v[2]), t, start + i);
                    }
                }
            }
            let modal = values.iter().fold(self.modal[k], |m, v| m.max(v[3].abs()));
            self.modal[k] = modal;
        }
        self.add_pins(s);
    }

    /// The pins of one sample.
    fn add_pins(&mut self, s: &SampleLoads) {
        let (t, nb) = (s.time, s.joints.len());
        for (k, j) in s.joints.iter().enumerate() {
            self.pins[k].see_hypot(j.force[0], j.force[1], t, k);
            self.residual = self.residual.max(j.moment.abs());
        }
        for (c, f) in s.cylinder_forces.iter().enumerate() {
            self.pins[nb + c].see(*f, t, c);
        }
    }

    /// [`EnvelopeBuilder::add`] without its shortcuts: every value of the sample in turn, the
    /// reference of its test.
    #[cfg(test)]
    pub(crate) fn add_one_at_a_time(&mut self, s: &SampleLoads) {
        let t = s.time;
        for (i, (section, v)) in self.sections.iter().zip(&s.sections).enumerate() {
            let k = section.boom - 1;
            let b = &mut self.booms[k];
            b[0].see(v[2], t, i);
            b[1].see(v[1], t, i);
            b[2].see(v[0], t, i);
            if let Some(p) = &self.properties[k] {
                b[3].see(nominal(p, v[0], v[2]), t, i);
            }
            self.modal[k] = self.modal[k].max(v[3].abs());
        }
        self.add_pins(s);
    }

    /// The envelope of the samples taken in.
    pub(crate) fn finish(self) -> LoadEnvelope {
        let rest = &self.at_rest;
        let nb = self.booms.len();
        let booms = (0..nb)
            .map(|k| {
                let of_boom = || {
                    self.sections
                        .iter()
                        .zip(&rest.sections)
                        .filter(move |(s, _)| s.boom == k + 1)
                        .map(|(_, v)| v)
                };
                let static_max = |q: usize| of_boom().map(|v| v[q].abs()).fold(0.0, f64::max);
                let [m, v, n, stress] = &self.booms[k];
                let abscissa = |t: &Tracker| self.sections[t.at].abscissa;
                let stress = self.properties[k].map(|p| {
                    let st = of_boom()
                        .map(|v| nominal(&p, v[0], v[2]))
                        .fold(0.0, f64::max);
                    (stress.peak(st), abscissa(stress))
                });
                BoomEnvelope {
                    boom: k + 1,
                    moment_n_m: m.peak(static_max(2)),
                    moment_abscissa_m: abscissa(m),
                    shear_n: v.peak(static_max(1)),
                    axial_n: n.peak(static_max(0)),
                    modal_moment_n_m: self.modal[k],
                    stress_pa: stress.map(|s| s.0),
                    stress_abscissa_m: stress.map(|s| s.1),
                }
            })
            .collect();
        let pins = self
            .pins
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let (pin, st) = if i < nb {
                    let f = rest.joints[i].force;
                    (format!("joint {}", i + 1), f[0].hypot(f[1]))
                } else {
                    (
                        format!("cylinder {}", i - nb + 1),
                        rest.cylinder_forces[i - nb].abs(),
                    )
                };
                PinEnvelope {
                    pin,
                    force_n: t.peak(st),
                }
            })
            .collect();
        LoadEnvelope {
            sections_per_boom: self.count,
            booms,
            pins,
            joint_moment_residual_n_m: self.residual,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A tracker of hypotenuses that skips the small ones keeps what one that computes every
    /// hypotenuse keeps, after every value: random legs from subnormal to near overflow, NaN,
    /// infinities, signed zeros and legs a few ulp from the largest so far.
    #[test]
    fn a_hypotenuse_is_skipped_only_where_it_cannot_be_the_largest() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let (mut skipping, mut computing) = (Tracker::default(), Tracker::default());
        let mut last = [1.0, 1.0];
        for i in 0..200_000 {
            let leg = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus, last: f64| {
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                sign * match rng.random_range(0..100) {
                    0 => f64::NAN,
                    1 if i > 190_000 => f64::INFINITY,
                    2..6 => 0.0,
                    6..40 => {
                        let bits = last.abs().to_bits();
                        f64::from_bits(bits.saturating_add_signed(rng.random_range(-3..4)))
                    }
                    _ => rng.random::<f64>() * 10f64.powi(rng.random_range(-320..300)),
                }
            };
            let (x, y) = (leg(&mut rng, last[0]), leg(&mut rng, last[1]));
            if x.is_finite() && y.is_finite() && x.hypot(y) >= computing.value {
                last = [x, y];
            }
            skipping.see_hypot(x, y, i as f64, i);
            computing.see(x.hypot(y), i as f64, i);
            let state = |t: &Tracker| (t.value.to_bits(), t.time.to_bits(), t.at);
            assert_eq!(
                state(&skipping),
                state(&computing),
                "value {i}: {x:e}, {y:e}"
            );
        }
        assert!(computing.value.is_infinite(), "{}", computing.value);
    }

    /// The stress bound is never below the nominal stress, over magnitudes from subnormal to
    /// near overflow and cross sections of every size; and without its margin it would be
    /// below at some of them (so the margin is needed).
    #[test]
    fn the_stress_bound_is_never_below_the_stress() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let magnitude = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus| {
            let v = rng.random::<f64>() * 10f64.powi(rng.random_range(-320..300));
            if rng.random::<bool>() {
                v
            } else {
                -v
            }
        };
        let mut tight = 0;
        for _ in 0..200_000 {
            let p = BoomSection {
                area: magnitude(&mut rng).abs().max(1e-300),
                section_modulus: magnitude(&mut rng).abs().max(1e-300),
            };
            let (n, m) = (magnitude(&mut rng), magnitude(&mut rng));
            let exact = nominal(&p, n, m);
            if !exact.is_finite() {
                continue;
            }
            let reciprocals = (1.0 / p.area, 1.0 / p.section_modulus);
            let bound = nominal_at_most(reciprocals, n, m);
            assert!(
                exact <= bound,
                "{p:?}, n {n:e}, m {m:e}: {exact:e} > {bound:e}"
            );
            if exact > n.abs() * reciprocals.0 + m.abs() * reciprocals.1 {
                tight += 1;
            }
        }
        assert!(
            tight > 1000,
            "{tight} stresses above the bound without margin"
        );
    }
}
