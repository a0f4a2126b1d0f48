//! Dormand-Prince 8(5,3) with 7th-order dense output, after Hairer's DOP853 (Hairer, Norsett,
//! Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., section II.10; coefficients of
//! `dop853.f`): the explicit method of choice for smooth, oscillatory, non-stiff problems at
//! tight tolerances (the paper's undamped booms).
//!
//! Written here instead of using the `ode_solvers` crate, for measured reasons (docs/solver.md):
//! the crate allocates vectors for every stage and every dense-output term (about 40 % of the
//! run time of the `hold` case went there), always spends the 3 extra evaluations of the dense
//! output even on steps without a sample, and evaluates stage 12 at t instead of t + h, which is
//! wrong for time-dependent right-hand sides (driven cylinders). Here every buffer is allocated
//! once, the dense output is formed only for steps that contain a sample, and the step-size
//! controller is Hairer's with the PI stabilization beta = 0.04 (his suggested value; it cut the
//! rejected steps of `hold` from 26 % to 11 % and the evaluations by 12 %).
//!
//! The local error estimate is the 5th/3rd-order combination of DOP853,
//!   err = |h| sqrt(sum (e5_i / sk_i)^2 / (n (sum (e5_i / sk_i)^2 + 0.01 sum (e3_i / sk_i)^2))),
//! sk_i = atol + rtol max(|y_i|, |y1_i|), and the step size h_new = h / clamp(err^(1/8 - 0.2 beta)
//! / err_old^beta / 0.9, 1/6, 3).
//!
//! The integration is one async function (`run`) whose evaluations go through
//! [`super::lockstep::Evaluate`]: alone ([`Dop853Integrator`]) every evaluation is answered at
//! once and it runs as the plain loop; [`integrate_pair`] steps two integrations in lock step,
//! each with its own step sizes, so that their evaluations can share one call.

// The coefficients keep every digit printed in dop853.f, so that they can be checked against it
// line by line; the compiler rounds them to the nearest f64.
#![allow(clippy::excessive_precision)]

use super::lockstep::{alone, in_pair, Alone, Evaluate, Lane, PairedRhs};
use super::{
    Integrator, Observer, OdeSystem, OutputGrid, SolveError, SolveFailure, SolverSettings,
    SolverStatistics, WallClock,
};
use std::rc::Rc;

/// DOP853 behind [`Integrator`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Dop853Integrator;

const SAFETY: f64 = 0.9;
const BETA: f64 = 0.04;
/// h_new / h stays within [FAC_MIN, FAC_MAX] (Hairer's fac1, fac2).
const FAC_MIN: f64 = 0.333;
const FAC_MAX: f64 = 6.0;

/// Nodes c_i of stages 1..=16 (stage 13 is the FSAL evaluation at t + h).
const C: [f64; 16] = [
    0.0,
    0.526001519587677318785587544488E-01,
    0.789002279381515978178381316732E-01,
    0.118350341907227396726757197510E+00,
    0.281649658092772603273242802490E+00,
    0.333333333333333333333333333333E+00,
    0.25E+00,
    0.307692307692307692307692307692E+00,
    0.651282051282051282051282051282E+00,
    0.6E+00,
    0.857142857142857142857142857142E+00,
    1.0,
    1.0,
    0.1E+00,
    0.2E+00,
    0.777777777777777777777777777778E+00,
];

/// a_ij of stages 2..=12 and 14..=16 (row i - 1 for stage i, column j - 1 for stage j);
/// row 12 (stage 13) is unused.
#[rustfmt::skip]
const A: [[f64; 15]; 16] = {
    let mut a = [[0.0; 15]; 16];
    a[1][0] = 5.26001519587677318785587544488E-2;
    a[2][0] = 1.97250569845378994544595329183E-2;
    a[2][1] = 5.91751709536136983633785987549E-2;
    a[3][0] = 2.95875854768068491816892993775E-2;
    a[3][2] = 8.87627564304205475450678981324E-2;
    a[4][0] = 2.41365134159266685502369798665E-1;
    a[4][2] = -8.84549479328286085344864962717E-1;
    a[4][3] = 9.24834003261792003115737966543E-1;
    a[5][0] = 3.7037037037037037037037037037E-2;
    a[5][3] = 1.70828608729473871279604482173E-1;
    a[5][4] = 1.25467687566822425016691814123E-1;
    a[6][0] = 3.7109375E-2;
    a[6][3] = 1.70252211019544039314978060272E-1;
    a[6][4] = 6.02165389804559606850219397283E-2;
    a[6][5] = -1.7578125E-2;
    a[7][0] = 3.70920001185047927108779319836E-2;
    a[7][3] = 1.70383925712239993810214054705E-1;
    a[7][4] = 1.07262030446373284651809199168E-1;
    a[7][5] = -1.53194377486244017527936158236E-2;
    a[7][6] = 8.27378916381402288758473766002E-3;
    a[8][0] = 6.24110958716075717114429577812E-1;
    a[8][3] = -3.36089262944694129406857109825E0;
    a[8][4] = -8.68219346841726006818189891453E-1;
    a[8][5] = 2.75920996994467083049415600797E1;
    a[8][6] = 2.01540675504778934086186788979E1;
    a[8][7] = -4.34898841810699588477366255144E1;
    a[9][0] = 4.77662536438264365890433908527E-1;
    a[9][3] = -2.48811461997166764192642586468E0;
    a[9][4] = -5.90290826836842996371446475743E-1;
    a[9][5] = 2.12300514481811942347288949897E1;
    a[9][6] = 1.52792336328824235832596922938E1;
    a[9][7] = -3.32882109689848629194453265587E1;
    a[9][8] = -2.03312017085086261358222928593E-2;
    a[10][0] = -9.3714243008598732571704021658E-1;
    a[10][3] = 5.18637242884406370830023853209E0;
    a[10][4] = 1.09143734899672957818500254654E0;
    a[10][5] = -8.14978701074692612513997267357E0;
    a[10][6] = -1.85200656599969598641566180701E1;
    a[10][7] = 2.27394870993505042818970056734E1;
    a[10][8] = 2.49360555267965238987089396762E0;
    a[10][9] = -3.0467644718982195003823669022E0;
    a[11][0] = 2.27331014751653820792359768449E0;
    a[11][3] = -1.05344954667372501984066689879E1;
    a[11][4] = -2.00087205822486249909675718444E0;
    a[11][5] = -1.79589318631187989172765950534E1;
    a[11][6] = 2.79488845294199600508499808837E1;
    a[11][7] = -2.85899827713502369474065508674E0;
    a[11][8] = -8.87285693353062954433549289258E0;
    a[11][9] = 1.23605671757943030647266201528E1;
    a[11][10] = 6.43392746015763530355970484046E-1;
    // Stages 14..16 of the dense output.
    a[13][0] = 5.61675022830479523392909219681E-2;
    a[13][6] = 2.53500210216624811088794765333E-1;
    a[13][7] = -2.46239037470802489917441475441E-1;
    a[13][8] = -1.24191423263816360469010140626E-1;
    a[13][9] = 1.5329179827876569731206322685E-1;
    a[13][10] = 8.20105229563468988491666602057E-3;
    a[13][11] = 7.56789766054569976138603589584E-3;
    a[13][12] = -8.298E-3;
    a[14][0] = 3.18346481635021405060768473261E-2;
    a[14][5] = 2.83009096723667755288322961402E-2;
    a[14][6] = 5.35419883074385676223797384372E-2;
    a[14][7] = -5.49237485713909884646569340306E-2;
    a[14][10] = -1.08347328697249322858509316994E-4;
    a[14][11] = 3.82571090835658412954920192323E-4;
    a[14][12] = -3.40465008687404560802977114492E-4;
    a[14][13] = 1.41312443674632500278074618366E-1;
    a[15][0] = -4.28896301583791923408573538692E-1;
    a[15][5] = -4.69762141536116384314449447206E0;
    a[15][6] = 7.68342119606259904184240953878E0;
    a[15][7] = 4.06898981839711007970213554331E0;
    a[15][8] = 3.56727187455281109270669543021E-1;
    a[15][12] = -1.39902416515901462129418009734E-3;
    a[15][13] = 2.9475147891527723389556272149E0;
    a[15][14] = -9.15095847217987001081870187138E0;
    a
};

/// Weights b_i of the 8th-order solution, stages 1..=12.
const B: [f64; 12] = [
    5.42937341165687622380535766363E-2,
    0.0,
    0.0,
    0.0,
    0.0,
    4.45031289275240888144113950566E0,
    1.89151789931450038304281599044E0,
    -5.8012039600105847814672114227E0,
    3.1116436695781989440891606237E-1,
    -1.52160949662516078556178806805E-1,
    2.01365400804030348374776537501E-1,
    4.47106157277725905176885569043E-2,
];

/// Entries of the state summed together in registers by the stage sums: two SSE2 vectors (the
/// four dense-output sums of a chunk take eight of the sixteen); the stage sums and the
/// weights take two chunks at a time where they can, so that the adds of one term do not wait
/// for each other.
const CHUNK: usize = 4;

/// `$at` (written with the width `$W`) at the entries i..i + W of 0..n, from the first entry:
/// as many of the first width as fit, then of the next, and so on (the last width 1 takes the
/// rest).
macro_rules! in_chunks {
    ($n:expr, [$($width:expr),+], |$i:ident, $W:ident| $at:expr) => {{
        let mut $i = 0;
        $({
            const $W: usize = $width;
            while $i + $W <= $n {
                $at;
                $i += $W;
            }
        })+
    }};
}

/// The stages (0-based) with a weight in B and E (and D): stages 2..=5 only feed later stages.
const WEIGHTED: [usize; 8] = [0, 5, 6, 7, 8, 9, 10, 11];

/// The 3rd-order estimate: sum b_i k_i - (bhh1 k1 + bhh2 k9 + bhh3 k12).
const BHH: [f64; 3] = [
    0.244094488188976377952755905512E+00,
    0.733846688281611857341361741547E+00,
    0.220588235294117647058823529412E-01,
];

/// The 5th-order error weights e_i, stages 1..=12.
const E: [f64; 12] = [
    0.1312004499419488073250102996E-01,
    0.0,
    0.0,
    0.0,
    0.0,
    -0.1225156446376204440720569753E+01,
    -0.4957589496572501915214079952E+00,
    0.1664377182454986536961530415E+01,
    -0.3503288487499736816886487290E+00,
    0.3341791187130174790297318841E+00,
    0.8192320648511571246570742613E-01,
    -0.2235530786388629525884427845E-01,
];

/// Dense-output coefficients d_{i, j} of rcont5..rcont8 (rows) for stages 1..=16 (columns).
const D: [[f64; 16]; 4] = [
    [
        -0.84289382761090128651353491142E+01,
        0.0,
        0.0,
        0.0,
        0.0,
        0.56671495351937776962531783590E+00,
        -0.30689499459498916912797304727E+01,
        0.23846676565120698287728149680E+01,
        0.21170345824450282767155149946E+01,
        -0.87139158377797299206789907490E+00,
        0.22404374302607882758541771650E+01,
        0.63157877876946881815570249290E+00,
        -0.88990336451333310820698117400E-01,
        0.18148505520854727256656404962E+02,
        -0.91946323924783554000451984436E+01,
        -0.44360363875948939664310572000E+01,
    ],
    [
        0.10427508642579134603413151009E+02,
        0.0,
        0.0,
        0.0,
        0.0,
        0.24228349177525818288430175319E+03,
        0.16520045171727028198505394887E+03,
        -0.37454675472269020279518312152E+03,
        -0.22113666853125306036270938578E+02,
        0.77334326684722638389603898808E+01,
        -0.30674084731089398182061213626E+02,
        -0.93321305264302278729567221706E+01,
        0.15697238121770843886131091075E+02,
        -0.31139403219565177677282850411E+02,
        -0.93529243588444783865713862664E+01,
        0.35816841486394083752465898540E+02,
    ],
    [
        0.19985053242002433820987653617E+02,
        0.0,
        0.0,
        0.0,
        0.0,
        -0.38703730874935176555105901742E+03,
        -0.18917813819516756882830838328E+03,
        0.52780815920542364900561016686E+03,
        -0.11573902539959630126141871134E+02,
        0.68812326946963000169666922661E+01,
        -0.10006050966910838403183860980E+01,
        0.77771377980534432092869265740E+00,
        -0.27782057523535084065932004339E+01,
        -0.60196695231264120758267380846E+02,
        0.84320405506677161018159903784E+02,
        0.11992291136182789328035130030E+02,
    ],
    [
        -0.25693933462703749003312586129E+02,
        0.0,
        0.0,
        0.0,
        0.0,
        -0.15418974869023643374053993627E+03,
        -0.23152937917604549567536039109E+03,
        0.35763911791061412378285349910E+03,
        0.93405324183624310003907691704E+02,
        -0.37458323136451633156875139351E+02,
        0.10409964950896230045147246184E+03,
        0.29840293426660503123344363579E+02,
        -0.43533456590011143754432175058E+02,
        0.96324553959188282948394950600E+02,
        -0.39177261675615439165231486172E+02,
        -0.14972683625798562581422125276E+03,
    ],
];

/// Evaluate a stage into `w.k` ([`Work::eval_now`], else [`Work::eval_waiting`]): written
/// out at every call site, so that a run alone builds no future for its evaluations.
macro_rules! eval {
    ($w:expr, $ev:expr, $t:expr, $stage:expr, $from_y1:expr) => {{
        let (t, stage, from_y1) = ($t, $stage, $from_y1);
        if !$w.eval_now($ev, t, stage, from_y1) {
            $w.eval_waiting($ev, t, stage, from_y1).await;
        }
    }};
}

/// Buffers of one integration, allocated once.
struct Work {
    /// Stage derivatives k_1..k_16 (k_13 = f(t + h, y1)).
    k: Vec<Vec<f64>>,
    y: Vec<f64>,
    y1: Vec<f64>,
    stage: Vec<f64>,
    /// Dense-output polynomial coefficients rcont1..rcont8 of the last accepted step.
    rcont: Vec<Vec<f64>>,
    sample: Vec<f64>,
    /// sum_s b_s k_s and sum_s e_s k_s of the step attempt (scratch).
    b: Vec<f64>,
    e: Vec<f64>,
    evaluations: usize,
    failed_at: Option<f64>,
}

impl Work {
    /// The buffers of an integration from `y0`.
    fn new(y0: &[f64]) -> Work {
        let n = y0.len();
        Work {
            k: vec![vec![0.0; n]; 16],
            y: y0.to_vec(),
            y1: vec![0.0; n],
            stage: vec![0.0; n],
            rcont: vec![vec![0.0; n]; 8],
            sample: vec![0.0; n],
            b: vec![0.0; n],
            e: vec![0.0; n],
            evaluations: 0,
            failed_at: None,
        }
    }

    /// Evaluate stage `stage` at t (from y1, or from the stage's state) where `ev` answers at
    /// once ([`Evaluate::now`]); false if it does not (then [`Work::eval_waiting`]).
    fn eval_now(&mut self, ev: &impl Evaluate, t: f64, stage: usize, from_y1: bool) -> bool {
        let x = if from_y1 { &self.y1 } else { &self.stage };
        if !ev.now(t, x, &mut self.k[stage]) {
            return false;
        }
        self.evaluated(t, stage);
        true
    }

    /// [`Work::eval_now`] through the evaluator's [`Evaluate::rhs`], waiting for it.
    async fn eval_waiting(&mut self, ev: &impl Evaluate, t: f64, stage: usize, from_y1: bool) {
        let x = if from_y1 { &self.y1 } else { &self.stage };
        ev.rhs(t, x, &mut self.k[stage]).await;
        self.evaluated(t, stage);
    }

    fn evaluated(&mut self, t: f64, stage: usize) {
        self.evaluations += 1;
        if self.failed_at.is_none() && !super::all_finite(&self.k[stage]) {
            self.failed_at = Some(t);
        }
    }

    /// stage = y + h sum_j a[row][j] k_j over the stages before `row` with a weight, each entry
    /// summed over j in order, up to two [`CHUNK`]s of entries at a time in registers.
    fn combine(&mut self, row: usize, h: f64) {
        let mut terms = [(0, 0.0); 15];
        let mut count = 0;
        for (j, &a) in A[row].iter().enumerate().take(row) {
            if a != 0.0 {
                // (h a) k_i, as h * a * k[i] associates.
                terms[count] = (j, h * a);
                count += 1;
            }
        }
        let terms = &terms[..count];
        let n = self.y.len();
        // rustfmt would break this line inside the method call.
        #[rustfmt::skip]
        in_chunks!(n, [2 * CHUNK, CHUNK, 1], |i, W| self.combine_at::<W>(i, terms));
    }

    /// [`Work::combine`] of entries i..i + W.
    #[inline(always)]
    fn combine_at<const W: usize>(&mut self, i: usize, terms: &[(usize, f64)]) {
        let mut s: [f64; W] = std::array::from_fn(|l| self.y[i + l]);
        for &(j, ha) in terms {
            let k = &self.k[j][i..i + W];
            for l in 0..W {
                s[l] += ha * k[l];
            }
        }
        self.stage[i..i + W].copy_from_slice(&s);
    }

    /// b_i = sum_s B_s k_s,i and e_i = sum_s E_s k_s,i, each summed over s in order from +0,
    /// up to two [`CHUNK`]s of entries at a time in registers. Stages 2..=5 have b_s = e_s = 0,
    /// and a sum from +0 is never -0, so their +-0 terms would change no bit: they are left
    /// out.
    fn weights(&mut self) {
        let n = self.y.len();
        in_chunks!(n, [2 * CHUNK, CHUNK, 1], |i, W| self.weights_at::<W>(i));
    }

    /// [`Work::weights`] of entries i..i + W.
    #[inline(always)]
    fn weights_at<const W: usize>(&mut self, i: usize) {
        let (mut b, mut e) = ([0.0; W], [0.0; W]);
        for s in WEIGHTED {
            let (bs, es) = (B[s], E[s]);
            let k = &self.k[s][i..i + W];
            for l in 0..W {
                b[l] += bs * k[l];
                e[l] += es * k[l];
            }
        }
        self.b[i..i + W].copy_from_slice(&b);
        self.e[i..i + W].copy_from_slice(&e);
    }

    /// rcont_{5+r} = h sum_j d_rj k_j of entries i..i + W, the four sums together in
    /// registers. Each entry is summed over j in order from -0 (as f64's `Sum` does); -0 + x
    /// is x, so the sum starts at stage 1's term. Stages 2..=5 have no weight: their terms
    /// 0 k_j are +-0 (k_j is finite here, else the step failed), which change a partial sum
    /// only where it is -0 (to +0 where some k_j is not negative), so only there are they
    /// added.
    #[inline(always)]
    fn dense_sums_at<const W: usize>(&mut self, i: usize, h: f64) {
        let k0 = &self.k[0][i..i + W];
        let mut r: [[f64; W]; 4] =
            std::array::from_fn(|r| std::array::from_fn(|l| D[r][0] * k0[l]));
        for (r, sums) in r.iter_mut().enumerate() {
            for (l, s) in sums.iter_mut().enumerate() {
                if s.to_bits() == (-0.0f64).to_bits() {
                    for (j, k) in self.k.iter().enumerate().take(5).skip(1) {
                        *s += D[r][j] * k[i + l];
                    }
                }
            }
        }
        for j in 5..16 {
            let k = &self.k[j][i..i + W];
            for (r, sums) in r.iter_mut().enumerate() {
                let d = D[r][j];
                for l in 0..W {
                    sums[l] += d * k[l];
                }
            }
        }
        for (r, sums) in r.iter().enumerate() {
            for l in 0..W {
                self.rcont[4 + r][i + l] = sums[l] * h;
            }
        }
    }

    /// Hairer's dense output of the accepted step (t, t + h): three more evaluations.
    async fn dense(&mut self, ev: &impl Evaluate, t: f64, h: f64) {
        let n = self.y.len();
        for row in [13, 14, 15] {
            self.combine(row, h);
            eval!(self, ev, t + C[row] * h, row, false);
        }
        for i in 0..n {
            let ydiff = self.y1[i] - self.y[i];
            let bspl = h * self.k[0][i] - ydiff;
            self.rcont[0][i] = self.y[i];
            self.rcont[1][i] = ydiff;
            self.rcont[2][i] = bspl;
            self.rcont[3][i] = ydiff - h * self.k[12][i] - bspl;
        }
        self.dense_sums(h);
    }

    /// rcont_{5+r} = h sum_j d_rj k_j, [`CHUNK`] entries at a time ([`Work::dense_sums_at`]).
    fn dense_sums(&mut self, h: f64) {
        let n = self.y.len();
        in_chunks!(n, [CHUNK, 1], |i, W| self.dense_sums_at::<W>(i, h));
    }

    /// The dense solution at t_old + theta h into `sample`.
    fn interpolate(&mut self, theta: f64) {
        let theta1 = 1.0 - theta;
        for i in 0..self.y.len() {
            let r = |m: usize| self.rcont[m][i];
            self.sample[i] = r(0)
                + theta
                    * (r(1)
                        + theta1
                            * (r(2)
                                + theta
                                    * (r(3)
                                        + theta1
                                            * (r(4)
                                                + theta
                                                    * (r(5) + theta1 * (r(6) + theta * r(7)))))));
        }
    }
}

/// Hairer's initial step for an 8th-order method (HINIT of dop853.f); two evaluations.
async fn initial_step(
    ev: &impl Evaluate,
    w: &mut Work,
    settings: &SolverSettings,
    t_end: f64,
) -> f64 {
    let n = w.y.len();
    let sk = |i: usize, y: &[f64]| settings.atol + settings.rtol * y[i].abs();
    let norm = |v: &[f64], y: &[f64]| {
        ((0..n).map(|i| (v[i] / sk(i, y)).powi(2)).sum::<f64>() / n as f64).sqrt()
    };
    let dnf = norm(&w.k[0], &w.y);
    let dny = norm(&w.y, &w.y);
    let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
        1e-6
    } else {
        0.01 * dny / dnf
    };
    h = h.min(t_end);
    for i in 0..n {
        w.stage[i] = w.y[i] + h * w.k[0][i];
    }
    eval!(w, ev, h, 1, false);
    let der2 = ((0..n)
        .map(|i| ((w.k[1][i] - w.k[0][i]) / sk(i, &w.y)).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt()
        / h;
    let der12 = der2.max(dnf);
    let h1 = if der12 <= 1e-15 {
        (1e-6f64).max(h.abs() * 1e-3)
    } else {
        (0.01 / der12).powf(1.0 / 8.0)
    };
    (100.0 * h).min(h1).min(t_end)
}

impl Integrator for Dop853Integrator {
    fn name(&self) -> &'static str {
        "dop853"
    }

    fn integrate(
        &self,
        system: Rc<dyn OdeSystem>,
        x0: &[f64],
        grid: OutputGrid,
        settings: &SolverSettings,
        observer: Observer<'_>,
    ) -> Result<SolverStatistics, SolveFailure> {
        let system = &*system;
        alone(run(&Alone(system), system, x0, grid, settings, observer))
    }
}

/// Two DOP853 integrations in lock step ([`super::lockstep`]), each of its system from its
/// x(0) over its grid with its settings and observer, their evaluations through `pair`: each
/// gives what [`Dop853Integrator`] gives it alone.
pub(crate) fn integrate_pair(
    systems: [&dyn OdeSystem; 2],
    pair: &dyn PairedRhs,
    x0: [&[f64]; 2],
    grids: [OutputGrid; 2],
    settings: [&SolverSettings; 2],
    observers: [Observer<'_>; 2],
) -> [Result<SolverStatistics, SolveFailure>; 2] {
    let lanes = [Lane::default(), Lane::default()];
    let [first, second] = observers;
    let (a, b) = in_pair(
        run(&&lanes[0], systems[0], x0[0], grids[0], settings[0], first),
        run(&&lanes[1], systems[1], x0[1], grids[1], settings[1], second),
        [&lanes[0], &lanes[1]],
        pair,
    );
    [a, b]
}

/// The integration of `system` from x(0) = `x0` over `grid`, its evaluations through `ev`.
async fn run(
    ev: &impl Evaluate,
    system: &dyn OdeSystem,
    x0: &[f64],
    grid: OutputGrid,
    settings: &SolverSettings,
    observer: Observer<'_>,
) -> Result<SolverStatistics, SolveFailure> {
    let n = x0.len();
    let mut w = Work::new(x0);
    let mut stats = SolverStatistics::default();
    let samples = grid.len();
    let t_end = grid.t_end;
    let mut next_sample = 1;
    let fail = |error: SolveError, w: &Work, stats: &SolverStatistics| SolveFailure {
        error,
        statistics: SolverStatistics {
            rhs_evaluations: w.evaluations,
            ..*stats
        },
    };
    if observer(0.0, x0).is_break() {
        return Err(fail(SolveError::Interrupted { t: 0.0 }, &w, &stats));
    }
    let equations_failed = |t: f64| {
        system
            .failure()
            .map(|source| SolveError::System { t, source })
            .unwrap_or(SolveError::NonFinite { t })
    };
    w.y1.copy_from_slice(&w.y);
    eval!(w, ev, 0.0, 0, true);
    if let Some(t) = w.failed_at {
        return Err(fail(equations_failed(t), &w, &stats));
    }
    let mut h = initial_step(ev, &mut w, settings, t_end).await;
    let expo = 1.0 / 8.0 - BETA * 0.2;
    let mut err_old: f64 = 1e-4;
    let mut rejected_last = false;
    let (mut stiff_steps, mut calm_steps) = (0usize, 0usize);
    let mut t = 0.0;
    let mut attempts = 0;
    let clock = WallClock::start(settings);
    while next_sample < samples {
        attempts += 1;
        // The clock is read every 64 attempts (about 800 evaluations): free beside them.
        if attempts % 64 == 0 {
            if let Err(error) = clock.check(t) {
                return Err(fail(error, &w, &stats));
            }
        }
        if attempts > settings.max_steps {
            return Err(fail(
                SolveError::TooManySteps {
                    t,
                    steps: settings.max_steps,
                },
                &w,
                &stats,
            ));
        }
        if 0.1 * h.abs() <= f64::EPSILON * t.abs().max(t_end) || !h.is_finite() {
            let error = match w.failed_at {
                Some(tf) => equations_failed(tf),
                None => SolveError::StepSizeTooSmall { t },
            };
            return Err(fail(error, &w, &stats));
        }
        let last = t + 1.01 * h >= t_end;
        if last {
            h = t_end - t;
        }
        for row in 1..12 {
            w.combine(row, h);
            eval!(w, ev, t + C[row] * h, row, false);
        }
        w.weights();
        let mut err = 0.0;
        let mut err3 = 0.0;
        for i in 0..n {
            let (b, e) = (w.b[i], w.e[i]);
            w.y1[i] = w.y[i] + h * b;
            let bhh = b - BHH[0] * w.k[0][i] - BHH[1] * w.k[8][i] - BHH[2] * w.k[11][i];
            let sk = settings.atol + settings.rtol * w.y[i].abs().max(w.y1[i].abs());
            err += (e / sk) * (e / sk);
            err3 += (bhh / sk) * (bhh / sk);
        }
        let mut deno = err + 0.01 * err3;
        if deno <= 0.0 {
            deno = 1.0;
        }
        let err = h.abs() * err * (1.0 / (deno * n as f64)).sqrt();
        let fac11 = err.powf(expo);
        if err <= 1.0 && err.is_finite() {
            let fac = (fac11 / err_old.powf(BETA) / SAFETY).clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
            let mut h_new = (h / fac).min(t_end);
            err_old = err.max(1e-4);
            stats.steps += 1;
            // Failures seen in rejected trial steps did not stop this one; a failure from
            // here on does: no sample of this step would be valid.
            w.failed_at = None;
            eval!(w, ev, t + h, 12, true);
            if w.failed_at.is_some() {
                return Err(fail(equations_failed(t + h), &w, &stats));
            }
            if rejected_last {
                h_new = h_new.min(h);
            }
            rejected_last = false;
            // Hairer's stiffness test: h |lambda| estimated from the last stage and the new
            // point; beyond 6.1 (the stability boundary) 15 times in a row (a run of 6
            // steps within it resets the count), the step is held by stability.
            let (mut num, mut den) = (0.0, 0.0);
            for i in 0..n {
                num += (w.k[12][i] - w.k[11][i]).powi(2);
                den += (w.y1[i] - w.stage[i]).powi(2);
            }
            if den > 0.0 && h.abs() * (num / den).sqrt() > 6.1 {
                (stiff_steps, calm_steps) = (stiff_steps + 1, 0);
                if stiff_steps == 15 && stats.stiff_at.is_none() {
                    stats.stiff_at = Some(t + h);
                }
            } else {
                calm_steps += 1;
                if calm_steps == 6 {
                    stiff_steps = 0;
                }
            }
            let t_new = if last { t_end } else { t + h };
            if grid.time(next_sample) <= t_new {
                w.dense(ev, t, h).await;
                if let Some(tf) = w.failed_at {
                    return Err(fail(equations_failed(tf), &w, &stats));
                }
                while next_sample < samples && grid.time(next_sample) <= t_new {
                    let ts = grid.time(next_sample);
                    let flow = if next_sample + 1 == samples && last {
                        observer(t_end, &w.y1)
                    } else {
                        w.interpolate((ts - t) / h);
                        observer(ts, &w.sample)
                    };
                    next_sample += 1;
                    if flow.is_break() {
                        return Err(fail(SolveError::Interrupted { t: ts }, &w, &stats));
                    }
                }
            }
            w.y.copy_from_slice(&w.y1);
            let (first, rest) = w.k.split_at_mut(12);
            first[0].copy_from_slice(&rest[0]);
            t = t_new;
            h = h_new;
        } else {
            let fac = if err.is_finite() {
                (fac11 / SAFETY).min(1.0 / FAC_MIN)
            } else {
                1.0 / FAC_MIN
            };
            if stats.steps > 0 {
                stats.rejected_steps += 1;
            }
            rejected_last = true;
            h /= fac;
        }
    }
    stats.rhs_evaluations = w.evaluations;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Buffers of `n` entries with random stages and states, some of them +0 and -0 (the
    /// signed zeros the sums must keep).
    fn work(n: usize, rng: &mut rand_xoshiro::Xoshiro256PlusPlus) -> Work {
        let value = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus| match rng.random_range(0..8) {
            0 => 0.0,
            1 => -0.0,
            _ => rng.random_range(-1e3..1e3),
        };
        let v = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus| {
            (0..n).map(|_| value(rng)).collect::<Vec<f64>>()
        };
        let mut w = Work::new(&v(rng));
        w.y1 = v(rng);
        w.k = (0..16).map(|_| v(rng)).collect();
        w
    }

    /// The stage sums, the weights and the dense output's sums, in registers a chunk at a
    /// time and without the tableau's zeros, give the bits of the plain sums over every stage
    /// (the code before, which added the zero terms), signed zeros included, at every size
    /// (whole chunks and the rest).
    #[test]
    fn the_sums_give_the_bits_of_the_plain_sums() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for n in 1..=13 {
            for _ in 0..200 {
                let mut w = work(n, &mut rng);
                // An entry whose stages are all zeros, with the signs that make the weightless
                // stages 2..=5 matter for one dense sum: d_r1 k_1 = -0, a +0 term from stages
                // 2..=5, then only -0 terms.
                let (i, r) = (rng.random_range(0..n), rng.random_range(0..4));
                for (j, k) in w.k.iter_mut().enumerate() {
                    let sign = if (1..5).contains(&j) {
                        1.0
                    } else {
                        -D[r][j].signum()
                    };
                    k[i] = sign * 0.0;
                }
                let h = rng.random_range(1e-5..1e-2);
                for row in (1..12).chain(13..16) {
                    w.combine(row, h);
                    let plain: Vec<f64> = (0..n)
                        .map(|i| {
                            let mut s = w.y[i];
                            for j in 0..row {
                                if A[row][j] != 0.0 {
                                    s += h * A[row][j] * w.k[j][i];
                                }
                            }
                            s
                        })
                        .collect();
                    assert_eq!(bits(&w.stage), bits(&plain), "row {row}, n {n}");
                }
                w.weights();
                let plain = |weights: &[f64; 12]| -> Vec<f64> {
                    (0..n)
                        .map(|i| {
                            let mut s = 0.0;
                            for (j, &c) in weights.iter().enumerate() {
                                s += c * w.k[j][i];
                            }
                            s
                        })
                        .collect()
                };
                assert_eq!(bits(&w.b), bits(&plain(&B)), "b, n {n}");
                assert_eq!(bits(&w.e), bits(&plain(&E)), "e, n {n}");
                w.dense_sums(h);
                for (r, d) in D.iter().enumerate() {
                    let plain: Vec<f64> = (0..n)
                        .map(|i| {
                            let s: f64 = d.iter().zip(&w.k).map(|(&d, k)| d * k[i]).sum();
                            s * h
                        })
                        .collect();
                    assert_eq!(
                        bits(&w.rcont[4 + r]),
                        bits(&plain),
                        "rcont {}, n {n}",
                        r + 5
                    );
                }
            }
        }
    }

    /// What the arithmetic of a step leaves out is what the tableau has: stage 1 in every row
    /// that [`Work::combine`] forms, and no weight of stages 2..=5 in B, E or D.
    #[test]
    fn the_skipped_terms_are_the_tableaus_zeros() {
        for row in (1..12).chain(13..16) {
            assert_ne!(A[row][0], 0.0, "row {row}");
        }
        for s in 0..12 {
            let weighted = WEIGHTED.contains(&s);
            assert_eq!(weighted, B[s] != 0.0 || E[s] != 0.0, "stage {}", s + 1);
        }
        for d in &D {
            for (s, &d) in d.iter().enumerate() {
                assert_eq!((1..5).contains(&s), d == 0.0, "stage {}", s + 1);
            }
        }
    }
}
