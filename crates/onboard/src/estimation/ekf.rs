//! Pose estimation: an error-state extended Kalman filter fusing IMU and motion capture
//! (Sec. III-C), with accelerometer and gyroscope biases.
//!
//! Nominal state: position p_WB, velocity v_WB, attitude q_WB, accelerometer bias b_a (B),
//! gyroscope bias b_g (B). Error state (15): dp, dv, dtheta (body-frame, right-multiplied:
//! q = q^ (x) exp(dtheta)), db_a, db_g. The IMU drives the prediction; motion-capture position
//! and attitude are the measurements.
//!
//! Latency: a motion-capture pose arrives `latency` after it was captured. The filter keeps a
//! short history of its own nominal states and forms the innovation against the state at the
//! capture time, then applies the correction to the present state and (lazily) to the history (so the
//! next, overlapping, measurement does not correct twice). This is the usual one-shot
//! approximation of a delayed update (the covariance is the present one).

use crate::math::{Mat3, Quat, Vec3, all_finite, skew};
use crate::params::GRAVITY;
use nalgebra::SMatrix;
use serde::{Deserialize, Serialize};

type Mat15 = SMatrix<f64, 15, 15>;

/// Noise model of the filter. Defaults match the simulator's default sensors (a Phidgets
/// 1044-class IMU at 250 Hz and a Vive-class motion capture); they are the filter's tuning.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EkfParams {
    /// Accelerometer white noise per sample, m/s^2. Default 0.05.
    pub accel_noise: f64,
    /// Gyroscope white noise per sample, rad/s. Default 0.003.
    pub gyro_noise: f64,
    /// Accelerometer bias random walk, m/s^2 per sqrt(s). Default 1e-3.
    pub accel_bias_walk: f64,
    /// Gyroscope bias random walk, rad/s per sqrt(s). Default 1e-4.
    pub gyro_bias_walk: f64,
    /// Motion-capture position noise (1 sigma), m. Default 5e-4.
    pub mocap_position_noise: f64,
    /// Motion-capture attitude noise (1 sigma), rad. Default 2e-3.
    pub mocap_attitude_noise: f64,
    /// Initial accelerometer bias uncertainty (1 sigma), m/s^2. Default 0.1.
    pub initial_accel_bias_sigma: f64,
    /// Initial gyroscope bias uncertainty (1 sigma), rad/s. Default 0.01.
    pub initial_gyro_bias_sigma: f64,
    /// Innovation gate: squared Mahalanobis distance above which a pose is rejected. Default 100
    /// (chi-square with 6 degrees of freedom is below 23 with probability 0.999).
    pub gate: f64,
    /// Consecutive rejected poses after which the filter trusts the motion capture again: position
    /// and attitude are reset to the pose and their uncertainty re-inflated. Default 10 (0.1 s at
    /// 100 Hz): one wild pose is an outlier, ten in a row mean the filter is the one that is wrong.
    pub reset_after_rejections: u32,
}

impl Default for EkfParams {
    fn default() -> Self {
        Self {
            accel_noise: 0.05,
            gyro_noise: 0.003,
            accel_bias_walk: 1e-3,
            gyro_bias_walk: 1e-4,
            mocap_position_noise: 5e-4,
            mocap_attitude_noise: 2e-3,
            initial_accel_bias_sigma: 0.1,
            initial_gyro_bias_sigma: 0.01,
            gate: 100.0,
            reset_after_rejections: 10,
        }
    }
}

const HISTORY: usize = 32;
/// The accepted poses' corrections the history keeps for its lazy update: a stored state takes
/// the corrections since it was stored when it is read, in order, so it is the very number the
/// correction of every stored state on every pose would give. A stored state that would miss more
/// than this many (poses far more often than IMU samples) is brought up to date with the whole
/// history first.
const CORRECTIONS: usize = 32;

#[inline]
fn sq(x: f64) -> f64 {
    x * x
}

/// `Phi P Phi^T` for the block-sparse transition of the error state (dp, dv, dtheta, db_a, db_g):
///
/// ```text
///         | I  I dt  0  0  0    |
///         | 0  I     A  B  0    |   A = -R [a]x dt, B = -R dt,
/// Phi =   | 0  0     C  0  -I dt|   C = I - [w]x dt
///         | 0  0     0  I  0    |
///         | 0  0     0  0  I    |
/// ```
///
/// Only the non-identity blocks are multiplied (the same sums as the dense product without its
/// zero terms, so equal up to rounding; three quarters of the onboard step went into the dense
/// form), in place, with no copy of the 15x15 matrix. Only the upper triangle of the symmetric
/// result is computed and mirrored onto the lower, so `p` stays exactly symmetric: entry
/// `(i, j)`, `i <= j`, is row `i` of `M = Phi P` times row `j` of `Phi`. The upper triangle pairs
/// the expensive rows of `Phi` (the velocity's and the attitude's) with the cheap rows of `M`
/// above them (the position's), so it takes 594 multiplications against the lower triangle's 783
/// (the form before; the tests keep its result as a reference). The same matrix up to rounding.
#[allow(clippy::needless_range_loop)]
fn propagate_upper(p: &mut Mat15, dt: f64, a: &Mat3, b: &Mat3, c: &Mat3) {
    // Column-major storage: `x[j][i]` is entry (i, j).
    let m = &mut p.data.0;
    // M = Phi P, column by column (each column of M from the same column of P), only the
    // entries read below: rows 0..3 of all columns, rows 3..6 of the columns 3..15, rows 6..9
    // of the columns 6..15; the bias rows (9..15) are P's. The entries not written are below
    // the diagonal (the mirror overwrites them).
    for (j, mj) in m.iter_mut().enumerate() {
        let pj = *mj;
        for i in 0..3 {
            mj[i] = pj[i] + pj[3 + i] * dt;
        }
        if j >= 3 {
            for i in 0..3 {
                mj[3 + i] = pj[3 + i]
                    + (a[(i, 0)] * pj[6] + a[(i, 1)] * pj[7] + a[(i, 2)] * pj[8])
                    + (b[(i, 0)] * pj[9] + b[(i, 1)] * pj[10] + b[(i, 2)] * pj[11]);
            }
        }
        if j >= 6 {
            for i in 0..3 {
                mj[6 + i] =
                    (c[(i, 0)] * pj[6] + c[(i, 1)] * pj[7] + c[(i, 2)] * pj[8]) - pj[12 + i] * dt;
            }
        }
    }
    // M Phi^T, by block columns, rows from 0 to the block's last: columns 0..3 read M's columns
    // 0..6, columns 3..6 M's 3..12, columns 6..9 M's 6..9 and 12..15: written in that order,
    // each reads only columns not yet overwritten (6..9 row by row). The bias columns are M's.
    for k in 0..3 {
        for i in 0..3 {
            m[k][i] += m[3 + k][i] * dt;
        }
    }
    for k in 0..3 {
        for i in 0..6 {
            m[3 + k][i] = m[3 + k][i]
                + (m[6][i] * a[(k, 0)] + m[7][i] * a[(k, 1)] + m[8][i] * a[(k, 2)])
                + (m[9][i] * b[(k, 0)] + m[10][i] * b[(k, 1)] + m[11][i] * b[(k, 2)]);
        }
    }
    for i in 0..9 {
        let (m6, m7, m8) = (m[6][i], m[7][i], m[8][i]);
        for k in 0..3 {
            m[6 + k][i] = (m6 * c[(k, 0)] + m7 * c[(k, 1)] + m8 * c[(k, 2)]) - m[12 + k][i] * dt;
        }
    }
    mirror_upper(m);
}

/// The Cholesky factor of the symmetric 6x6 `s` (its lower triangle is read): `l` lower
/// triangular with `s = l l^T`, row-major (`l[i][j]`, `j <= i`), and the reciprocals of its
/// diagonal. `None` unless `s` is positive definite (a pivot not above 0, or NaN).
#[allow(clippy::needless_range_loop)]
fn cholesky6(s: &[[f64; 6]; 6]) -> Option<([[f64; 6]; 6], [f64; 6])> {
    let mut l = [[0.0f64; 6]; 6];
    let mut inv = [0.0f64; 6];
    // Column by column, each with its index a constant (the compiler then unrolls the inner
    // loops, which it left as loops over a bound it did not know).
    macro_rules! column {
        ($j:literal) => {{
            let j: usize = $j;
            let mut d = s[j][j];
            for k in 0..j {
                d -= l[j][k] * l[j][k];
            }
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            let ljj = libm::sqrt(d);
            let r = 1.0 / ljj;
            l[j][j] = ljj;
            inv[j] = r;
            for i in j + 1..6 {
                let mut x = s[i][j];
                for k in 0..j {
                    x -= l[i][k] * l[j][k];
                }
                l[i][j] = x * r;
            }
        }};
    }
    column!(0);
    column!(1);
    column!(2);
    column!(3);
    column!(4);
    column!(5);
    Some((l, inv))
}

/// `L^-1 r` by forward substitution, with [`cholesky6`]'s factor `l` and its diagonal's
/// reciprocals `inv`.
fn whiten(l: &[[f64; 6]; 6], inv: &[f64; 6], r: &[f64; 6]) -> [f64; 6] {
    let mut u = [0.0f64; 6];
    for i in 0..6 {
        let mut x = r[i];
        for k in 0..i {
            x -= l[i][k] * u[k];
        }
        u[i] = x * inv[i];
    }
    u
}

/// `P <- P - W W^T`, the upper triangle computed and mirrored (so `P` stays exactly symmetric),
/// in place: the covariance after a pose, with `W = P H^T L^-T` (`L L^T = S`), so that
/// `W W^T = P H^T S^-1 H P = K H P`. `w[k]` is W's column k, padded with a zero to 16 rows.
///
/// Entry `(i, j)` is `P(i, j) - sum_k W(i, k) W(j, k)`, the sum from `k = 0` up; entry `(j, i)`
/// would be the same products (`W(j, k) W(i, k)`, the same numbers) in the same order off the
/// same `P(j, i) = P(i, j)`, so computing either triangle gives the same matrix, bit for bit.
/// The upper one is taken by pairs of columns `(j, j + 1)`, `j` even, which need the same pairs of
/// rows (0..=j + 1): each pair of rows of W is read once for four entries. The pair's entry
/// below the diagonal, `(j + 1, j)`, is overwritten by the mirror. Column 14 alone, its row 14
/// alone (W's padding is row 15).
#[allow(clippy::needless_range_loop)]
fn covariance_update(cov: &mut Mat15, w: &[[f64; 16]; 6]) {
    // Column-major storage: `x[j][i]` is entry (i, j).
    let c = &mut cov.data.0;
    for jj in 0..7 {
        let j = 2 * jj;
        let b0 = [w[0][j], w[1][j], w[2][j], w[3][j], w[4][j], w[5][j]];
        let b1 = [
            w[0][j + 1],
            w[1][j + 1],
            w[2][j + 1],
            w[3][j + 1],
            w[4][j + 1],
            w[5][j + 1],
        ];
        // (`pair < 7` lets the compiler drop the bounds checks that `0..=jj` would keep.)
        for pair in 0..7 {
            if pair > jj {
                break;
            }
            let i = 2 * pair;
            let (mut s00, mut s01) = (0.0, 0.0);
            for (wk, b) in w.iter().zip(&b0) {
                s00 += wk[i] * b;
                s01 += wk[i + 1] * b;
            }
            let (mut s10, mut s11) = (0.0, 0.0);
            for (wk, b) in w.iter().zip(&b1) {
                s10 += wk[i] * b;
                s11 += wk[i + 1] * b;
            }
            c[j][i] -= s00;
            c[j][i + 1] -= s01;
            c[j + 1][i] -= s10;
            c[j + 1][i + 1] -= s11;
        }
    }
    let b = [w[0][14], w[1][14], w[2][14], w[3][14], w[4][14], w[5][14]];
    for pair in 0..7 {
        let i = 2 * pair;
        let (mut s0, mut s1) = (0.0, 0.0);
        for k in 0..6 {
            s0 += w[k][i] * b[k];
            s1 += w[k][i + 1] * b[k];
        }
        c[14][i] -= s0;
        c[14][i + 1] -= s1;
    }
    let mut s = 0.0;
    for k in 0..6 {
        s += w[k][14] * b[k];
    }
    c[14][14] -= s;
    mirror_upper(c);
}

/// Copy the upper triangle of a column-major 15x15 matrix (`x[j][i]` is entry (i, j)) onto its
/// lower triangle.
#[allow(clippy::needless_range_loop)]
fn mirror_upper(m: &mut [[f64; 15]; 15]) {
    for j in 1..15 {
        for i in 0..j {
            m[i][j] = m[j][i];
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Snapshot {
    t: f64,
    p: Vec3,
    q: Quat,
    /// The count of corrections (`Ekf::corrections_made`) this state has had.
    corrected: u32,
}

/// One accepted pose's correction of the stored states: `p += dp`, `q *= dth`.
#[derive(Clone, Copy, Debug)]
struct Correction {
    dp: Vec3,
    dth: Quat,
}

/// Bring `s` up to date: the corrections it has not had, in the order they were made.
#[inline]
fn catch_up(s: &mut Snapshot, corrections: &[Correction; CORRECTIONS], made: u32) {
    let mut n = s.corrected;
    while n != made {
        let c = &corrections[n as usize % CORRECTIONS];
        s.p += c.dp;
        s.q *= c.dth;
        n = n.wrapping_add(1);
    }
    s.corrected = made;
}

/// The filter.
#[derive(Clone, Debug)]
pub struct Ekf {
    params: EkfParams,
    initialised: bool,
    t: f64,
    p: Vec3,
    v: Vec3,
    q: Quat,
    b_a: Vec3,
    b_g: Vec3,
    cov: Mat15,
    omega: Vec3,
    specific_force_b: Vec3,
    history: [Snapshot; HISTORY],
    head: usize,
    len: usize,
    /// The newest stored states whose times fall strictly from the newest (at least 1 when
    /// `len > 0`, at most `len`).
    sorted: usize,
    /// The last `CORRECTIONS` corrections of the history, correction `n` at `n % CORRECTIONS`.
    corrections: [Correction; CORRECTIONS],
    /// Corrections made so far (wrapping).
    corrections_made: u32,
    last_update_t: f64,
    rejected_in_row: u32,
    resets: u32,
}

impl Ekf {
    /// A filter waiting for its first motion-capture pose.
    pub fn new(params: EkfParams) -> Self {
        let snap = Snapshot {
            t: 0.0,
            p: Vec3::zeros(),
            q: Quat::identity(),
            corrected: 0,
        };
        let correction = Correction {
            dp: Vec3::zeros(),
            dth: Quat::identity(),
        };
        Self {
            params,
            initialised: false,
            t: 0.0,
            p: Vec3::zeros(),
            v: Vec3::zeros(),
            q: Quat::identity(),
            b_a: Vec3::zeros(),
            b_g: Vec3::zeros(),
            cov: Mat15::identity(),
            omega: Vec3::zeros(),
            specific_force_b: Vec3::new(0.0, 0.0, GRAVITY),
            history: [snap; HISTORY],
            head: 0,
            len: 0,
            sorted: 0,
            corrections: [correction; CORRECTIONS],
            corrections_made: 0,
            last_update_t: 0.0,
            rejected_in_row: 0,
            resets: 0,
        }
    }

    /// Forget everything; wait for a pose again.
    pub fn reset(&mut self) {
        *self = Self::new(self.params);
    }

    /// Set the sensor noise the filter weighs the IMU and the motion capture by (the
    /// calibration's, measured in hover: `crate::calibration::sensors`): accelerometer and
    /// gyroscope per sample, motion-capture position and attitude per pose. A non-positive or
    /// non-finite value leaves that one as it is.
    pub fn set_noise(&mut self, accel: f64, gyro: f64, position: f64, attitude: f64) {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if ok(accel) {
            self.params.accel_noise = accel;
        }
        if ok(gyro) {
            self.params.gyro_noise = gyro;
        }
        if ok(position) {
            self.params.mocap_position_noise = position;
        }
        if ok(attitude) {
            self.params.mocap_attitude_noise = attitude;
        }
    }

    /// True once a motion-capture pose has initialised the filter.
    pub fn initialised(&self) -> bool {
        self.initialised
    }

    /// Estimated p_WB, m.
    pub fn position(&self) -> Vec3 {
        self.p
    }
    /// Estimated velocity of B in W, m/s.
    pub fn velocity(&self) -> Vec3 {
        self.v
    }
    /// Estimated q_WB.
    pub fn attitude(&self) -> Quat {
        self.q
    }
    /// Estimated R_WB.
    pub fn rotation(&self) -> Mat3 {
        *self.q.to_rotation_matrix().matrix()
    }
    /// Bias-corrected angular velocity in B, rad/s.
    pub fn angular_velocity(&self) -> Vec3 {
        self.omega
    }
    /// Bias-corrected specific force in B, m/s^2 (p'' + g e_z, rotated into B).
    pub fn specific_force(&self) -> Vec3 {
        self.specific_force_b
    }
    /// Estimated accelerometer bias, m/s^2.
    pub fn accel_bias(&self) -> Vec3 {
        self.b_a
    }
    /// Estimated gyroscope bias, rad/s.
    pub fn gyro_bias(&self) -> Vec3 {
        self.b_g
    }
    /// 1-sigma position uncertainty (largest axis), m.
    pub fn position_sigma(&self) -> f64 {
        libm::sqrt(self.cov[(0, 0)].max(self.cov[(1, 1)]).max(self.cov[(2, 2)]))
    }
    /// Time of the last accepted motion-capture update, s.
    pub fn last_update_time(&self) -> f64 {
        self.last_update_t
    }
    /// Consecutive rejected poses.
    pub fn rejected_in_row(&self) -> u32 {
        self.rejected_in_row
    }

    /// Propagate with one IMU sample (specific force `accel_b`, m/s^2, and rate `gyro_b`, rad/s)
    /// over `dt` s. Non-finite samples and non-positive `dt` are ignored.
    pub fn predict(&mut self, t: f64, dt: f64, accel_b: &Vec3, gyro_b: &Vec3) {
        if !self.initialised
            || !(dt > 0.0 && dt < 0.1)
            || !all_finite(accel_b)
            || !all_finite(gyro_b)
        {
            return;
        }
        let a_b = accel_b - self.b_a;
        let w_b = gyro_b - self.b_g;
        let r = self.rotation();
        let a_w = r * a_b - Vec3::new(0.0, 0.0, GRAVITY);
        self.p += self.v * dt + a_w * (0.5 * dt * dt);
        self.v += a_w * dt;
        self.q *= Quat::from_scaled_axis(w_b * dt);
        self.omega = w_b;
        self.specific_force_b = a_b;
        self.t = t;

        // Phi = I + F dt, F in blocks (see module doc and `propagate_upper`).
        let a = -(r * skew(&a_b)) * dt;
        let b = -r * dt;
        let c = Mat3::identity() - skew(&w_b) * dt;
        propagate_upper(&mut self.cov, dt, &a, &b, &c);
        let cov = &mut self.cov;
        let qv = sq(self.params.accel_noise * dt);
        let qt = sq(self.params.gyro_noise * dt);
        let qba = sq(self.params.accel_bias_walk) * dt;
        let qbg = sq(self.params.gyro_bias_walk) * dt;
        for k in 0..3 {
            cov[(3 + k, 3 + k)] += qv;
            cov[(6 + k, 6 + k)] += qt;
            cov[(9 + k, 9 + k)] += qba;
            cov[(12 + k, 12 + k)] += qbg;
        }
        self.push_history();
    }

    fn push_history(&mut self) {
        let newest_t = self.history[(self.head + HISTORY - 1) % HISTORY].t;
        self.sorted = if self.len > 0 && self.t > newest_t {
            (self.sorted + 1).min(HISTORY)
        } else {
            1
        };
        self.history[self.head] = Snapshot {
            t: self.t,
            p: self.p,
            q: self.q,
            corrected: self.corrections_made,
        };
        self.head = (self.head + 1) % HISTORY;
        self.len = (self.len + 1).min(HISTORY);
    }

    /// Store the present state as if an IMU sample at `t` had been fused (tests).
    #[cfg(test)]
    fn push_history_at(&mut self, t: f64) {
        self.t = t;
        self.push_history();
    }

    /// The stored state nearest to `t` (the present one if none is nearer), with every
    /// correction made since it was stored.
    ///
    /// The same state as the scan of every stored state from the newest (the first nearest
    /// wins): within the newest `sorted` states, whose times fall strictly from the newest, a
    /// state at or before `t` no nearer than the best means every older one of them is farther
    /// (`t - t_k` does not fall as `t_k` falls), so the scan skips them.
    fn snapshot_at(&self, t: f64) -> Snapshot {
        let mut best = None;
        let mut best_dt = libm::fabs(self.t - t);
        let mut k = 0;
        while k < self.len {
            let i = (self.head + HISTORY - 1 - k) % HISTORY;
            let tk = self.history[i].t;
            let d = libm::fabs(tk - t);
            if d < best_dt {
                best = Some(i);
                best_dt = d;
            } else if k < self.sorted && tk <= t {
                k = self.sorted;
                continue;
            }
            k += 1;
        }
        match best {
            Some(i) => {
                let mut s = self.history[i];
                catch_up(&mut s, &self.corrections, self.corrections_made);
                s
            }
            None => Snapshot {
                t: self.t,
                p: self.p,
                q: self.q,
                corrected: self.corrections_made,
            },
        }
    }

    /// Correct every stored state by `p += dp`, `q *= dth` (lazily: see `CORRECTIONS`).
    fn correct_history(&mut self, dp: Vec3, dth: Quat) {
        if self.len > 0 {
            // The stored states' counts rise from the oldest to the newest.
            let oldest = self.history[(self.head + HISTORY - self.len) % HISTORY].corrected;
            if self.corrections_made.wrapping_sub(oldest) as usize >= CORRECTIONS {
                for k in 0..self.len {
                    let s = &mut self.history[(self.head + HISTORY - 1 - k) % HISTORY];
                    catch_up(s, &self.corrections, self.corrections_made);
                }
            }
        }
        self.corrections[self.corrections_made as usize % CORRECTIONS] = Correction { dp, dth };
        self.corrections_made = self.corrections_made.wrapping_add(1);
    }

    /// Re-anchor position and attitude on a pose the gate kept rejecting; velocity and biases are
    /// kept, their uncertainty inflated so the next poses correct them.
    fn reset_to_pose(&mut self, t_capture: f64, r_p: &Vec3, q_meas: &Quat, q_past: &Quat) {
        let dth = q_past.inverse() * q_meas;
        self.p += r_p;
        self.q *= dth;
        self.correct_history(*r_p, dth);
        let mut cov = Mat15::zeros();
        for k in 0..3 {
            cov[(k, k)] = sq(self.params.mocap_position_noise) * 4.0;
            cov[(3 + k, 3 + k)] = 1.0;
            cov[(6 + k, 6 + k)] = sq(self.params.mocap_attitude_noise) * 4.0;
            cov[(9 + k, 9 + k)] = sq(self.params.initial_accel_bias_sigma);
            cov[(12 + k, 12 + k)] = sq(self.params.initial_gyro_bias_sigma);
        }
        self.cov = cov;
        self.last_update_t = t_capture;
        self.rejected_in_row = 0;
        self.resets += 1;
    }

    /// Times the filter re-anchored on the motion capture after rejecting it.
    pub fn resets(&self) -> u32 {
        self.resets
    }

    /// Fuse a motion-capture pose captured at `t_capture`. Returns false when the pose was
    /// rejected (non-finite, or outside the innovation gate).
    pub fn update_mocap(&mut self, t_capture: f64, p_wb: &Vec3, q_wb: &Quat) -> bool {
        if !all_finite(p_wb) || !q_wb.coords.iter().all(|x| x.is_finite()) {
            self.rejected_in_row += 1;
            return false;
        }
        if !self.initialised {
            self.p = *p_wb;
            self.q = *q_wb;
            self.v = Vec3::zeros();
            self.t = t_capture;
            let mut cov = Mat15::zeros();
            let sp = sq(self.params.mocap_position_noise) * 4.0;
            let sa = sq(self.params.mocap_attitude_noise) * 4.0;
            for k in 0..3 {
                cov[(k, k)] = sp;
                cov[(3 + k, 3 + k)] = 0.01;
                cov[(6 + k, 6 + k)] = sa;
                cov[(9 + k, 9 + k)] = sq(self.params.initial_accel_bias_sigma);
                cov[(12 + k, 12 + k)] = sq(self.params.initial_gyro_bias_sigma);
            }
            self.cov = cov;
            self.initialised = true;
            self.last_update_t = t_capture;
            self.len = 0;
            self.push_history();
            return true;
        }
        let past = self.snapshot_at(t_capture);
        let r_p = p_wb - past.p;
        let r_th = (past.q.inverse() * q_wb).scaled_axis();
        // H picks dp (0..3) and dtheta (6..9). S = H P H^T + R, its lower triangle.
        let idx = [0usize, 1, 2, 6, 7, 8];
        let c = &self.cov.data.0;
        let mut s = [[0.0f64; 6]; 6];
        for (a, &ia) in idx.iter().enumerate() {
            for (b, &ib) in idx.iter().enumerate().take(a + 1) {
                s[a][b] = c[ib][ia];
            }
        }
        let rp = sq(self.params.mocap_position_noise);
        let ra = sq(self.params.mocap_attitude_noise);
        for k in 0..3 {
            s[k][k] += rp;
            s[3 + k][3 + k] += ra;
        }
        // S = L L^T: no inverse. The whitened innovation u = L^-1 r gives the squared
        // Mahalanobis distance d2 = r^T S^-1 r = u^T u; W = P H^T L^-T gives the gain's
        // correction K r = P H^T S^-1 r = W u and the covariance's K H P = W W^T.
        let Some((l, inv)) = cholesky6(&s) else {
            self.rejected_in_row += 1;
            return false;
        };
        let u = whiten(&l, &inv, &[r_p.x, r_p.y, r_p.z, r_th.x, r_th.y, r_th.z]);
        let d2 = u.iter().map(|x| x * x).sum::<f64>();
        if !(d2 <= self.params.gate) {
            self.rejected_in_row += 1;
            if self.rejected_in_row >= self.params.reset_after_rejections {
                self.reset_to_pose(t_capture, &r_p, q_wb, &past.q);
                return true;
            }
            return false;
        }
        // W's columns: W L^T = P H^T (the columns of P at idx), by forward substitution.
        let mut w = [[0.0f64; 16]; 6];
        for k in 0..6 {
            let mut x = [0.0f64; 16];
            x[..15].copy_from_slice(&c[idx[k]]);
            for m in 0..k {
                let lkm = l[k][m];
                for (xi, wi) in x.iter_mut().zip(&w[m]) {
                    *xi -= lkm * wi;
                }
            }
            for xi in x.iter_mut() {
                *xi *= inv[k];
            }
            w[k] = x;
        }
        let mut dx = [0.0f64; 15];
        for (wk, uk) in w.iter().zip(&u) {
            for (d, wi) in dx.iter_mut().zip(wk) {
                *d += wi * uk;
            }
        }
        if !dx.iter().all(|x| x.is_finite()) {
            self.rejected_in_row += 1;
            return false;
        }
        let dp = Vec3::new(dx[0], dx[1], dx[2]);
        let dv = Vec3::new(dx[3], dx[4], dx[5]);
        let dth = Quat::from_scaled_axis(Vec3::new(dx[6], dx[7], dx[8]));
        self.p += dp;
        self.v += dv;
        self.q *= dth;
        self.b_a += Vec3::new(dx[9], dx[10], dx[11]);
        self.b_g += Vec3::new(dx[12], dx[13], dx[14]);
        self.correct_history(dp, dth);
        // P = (I - K H) P = P - W W^T, symmetric.
        covariance_update(&mut self.cov, &w);
        self.last_update_t = t_capture;
        self.rejected_in_row = 0;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SVector, Vector6};

    /// [`propagate_upper`]'s product on the lower triangle instead: the out-of-place form's lower
    /// triangle, mirrored onto the upper. The filter's result before the upper triangle's (its
    /// in-place loops computed these very numbers), kept as the tests' reference.
    fn propagate(p: &mut Mat15, dt: f64, a: &Mat3, b: &Mat3, c: &Mat3) {
        *p = propagate_out_of_place(p, dt, a, b, c);
        mirror_lower(&mut p.data.0);
    }

    /// Copy the lower triangle of a column-major 15x15 matrix (`x[j][i]` is entry (i, j)) onto its
    /// upper triangle.
    #[allow(clippy::needless_range_loop)]
    fn mirror_lower(m: &mut [[f64; 15]; 15]) {
        for j in 1..15 {
            for i in 0..j {
                m[j][i] = m[i][j];
            }
        }
    }

    type Mat6 = SMatrix<f64, 6, 6>;

    /// The block-sparse propagation equals the dense `Phi P Phi^T` up to rounding.
    #[test]
    fn sparse_propagation_matches_the_dense_product() {
        let dt = 0.004;
        let r = *Quat::from_scaled_axis(Vec3::new(0.3, -0.2, 1.1))
            .to_rotation_matrix()
            .matrix();
        let a_b = Vec3::new(0.4, -0.3, GRAVITY);
        let w_b = Vec3::new(0.2, 0.5, -0.7);
        let (a, b, c) = (
            -(r * skew(&a_b)) * dt,
            -r * dt,
            Mat3::identity() - skew(&w_b) * dt,
        );
        let p = coupled_covariance();
        let mut phi = Mat15::identity();
        phi.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(Mat3::identity() * dt));
        phi.fixed_view_mut::<3, 3>(3, 6).copy_from(&a);
        phi.fixed_view_mut::<3, 3>(3, 9).copy_from(&b);
        phi.fixed_view_mut::<3, 3>(6, 6).copy_from(&c);
        phi.fixed_view_mut::<3, 3>(6, 12)
            .copy_from(&(-Mat3::identity() * dt));
        let dense = phi * p * phi.transpose();
        let full = propagate_out_of_place(&p, dt, &a, &b, &c);
        let err = (dense - full).amax() / dense.amax();
        assert!(err < 1e-14, "relative difference {err}");
        // The lower triangle's form: the out-of-place one's lower triangle, mirrored.
        let mut sparse = p;
        propagate(&mut sparse, dt, &a, &b, &c);
        let err = (dense - sparse).amax() / dense.amax();
        assert!(err < 1e-14, "relative difference {err}");
        assert_eq!(sparse, sparse.transpose());
    }

    /// The upper triangle's `Phi P Phi^T` equals the dense product up to rounding (and the
    /// lower triangle's form), and is exactly symmetric.
    #[test]
    fn upper_propagation_matches_the_dense_product() {
        let dt = 0.004;
        let r = *Quat::from_scaled_axis(Vec3::new(-0.7, 0.4, 2.1))
            .to_rotation_matrix()
            .matrix();
        let a_b = Vec3::new(-0.6, 0.2, GRAVITY + 0.3);
        let w_b = Vec3::new(-0.4, 0.1, 0.9);
        let (a, b, c) = (
            -(r * skew(&a_b)) * dt,
            -r * dt,
            Mat3::identity() - skew(&w_b) * dt,
        );
        let p = coupled_covariance();
        let mut phi = Mat15::identity();
        phi.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(Mat3::identity() * dt));
        phi.fixed_view_mut::<3, 3>(3, 6).copy_from(&a);
        phi.fixed_view_mut::<3, 3>(3, 9).copy_from(&b);
        phi.fixed_view_mut::<3, 3>(6, 6).copy_from(&c);
        phi.fixed_view_mut::<3, 3>(6, 12)
            .copy_from(&(-Mat3::identity() * dt));
        let dense = phi * p * phi.transpose();
        let mut upper = p;
        propagate_upper(&mut upper, dt, &a, &b, &c);
        let err = (dense - upper).amax() / dense.amax();
        assert!(err < 1e-14, "relative difference {err}");
        let mut lower = p;
        propagate(&mut lower, dt, &a, &b, &c);
        let err = (lower - upper).amax() / dense.amax();
        assert!(err < 1e-15, "relative difference to the lower form {err}");
        assert_eq!(upper, upper.transpose());
    }

    /// A full symmetric positive definite covariance with all blocks coupled.
    fn coupled_covariance() -> Mat15 {
        let l = Mat15::from_fn(|i, j| {
            if i >= j {
                1.0 / (1.0 + (i + 2 * j) as f64) + if i == j { 0.5 } else { 0.0 }
            } else {
                0.0
            }
        });
        l * l.transpose()
    }

    /// The covariance update taking each column's sums off P in place is the one through a
    /// buffer of the sums, bit for bit.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn covariance_update_in_place_matches_the_buffered_one_bit_for_bit() {
        let p = coupled_covariance();
        let mut w = [[0.0f64; 16]; 6];
        for (k, wk) in w.iter_mut().enumerate() {
            for i in 0..15 {
                wk[i] = libm::sin((1 + k * 15 + i) as f64) * 0.3 / (1.0 + k as f64);
            }
        }
        let mut expect = p;
        let c = &mut expect.data.0;
        for j in 0..15 {
            let wj = [w[0][j], w[1][j], w[2][j], w[3][j], w[4][j], w[5][j]];
            let mut acc = [0.0f64; 16];
            for pair in j / 2..8 {
                let i = 2 * pair;
                let (mut a0, mut a1) = (0.0, 0.0);
                for (wk, b) in w.iter().zip(&wj) {
                    a0 += wk[i] * b;
                    a1 += wk[i + 1] * b;
                }
                acc[i] = a0;
                acc[i + 1] = a1;
            }
            for i in j..15 {
                c[j][i] -= acc[i];
            }
        }
        mirror_lower(c);
        let mut got = p;
        covariance_update(&mut got, &w);
        for (g, e) in got.iter().zip(expect.iter()) {
            assert_eq!(g.to_bits(), e.to_bits());
        }
    }

    /// The pose update through the Cholesky factor of S (no inverse) against the textbook
    /// matrix expressions with S's inverse: the squared Mahalanobis distance, the correction
    /// `K r` and the covariance `P - K H P`, equal up to rounding; the covariance exactly
    /// symmetric.
    #[test]
    fn the_pose_update_by_cholesky_matches_the_one_by_the_inverse() {
        let p0 = coupled_covariance() * 1e-4;
        let mut ekf = Ekf::new(EkfParams::default());
        ekf.update_mocap(0.0, &Vec3::zeros(), &Quat::identity());
        ekf.cov = p0;
        let (p_meas, q_meas) = (
            Vec3::new(1e-3, -2e-3, 5e-4),
            Quat::from_scaled_axis(Vec3::new(2e-3, 1e-3, -3e-3)),
        );
        assert!(ekf.update_mocap(0.0, &p_meas, &q_meas));
        // The textbook form.
        let idx = [0usize, 1, 2, 6, 7, 8];
        let e = EkfParams::default();
        let r_meas = Vector6::new(
            sq(e.mocap_position_noise),
            sq(e.mocap_position_noise),
            sq(e.mocap_position_noise),
            sq(e.mocap_attitude_noise),
            sq(e.mocap_attitude_noise),
            sq(e.mocap_attitude_noise),
        );
        let s = Mat6::from_fn(|a, b| p0[(idx[a], idx[b])]) + Mat6::from_diagonal(&r_meas);
        let s_inv = s.try_inverse().expect("S is invertible");
        let pht = SMatrix::<f64, 15, 6>::from_fn(|i, j| p0[(i, idx[j])]);
        let k = pht * s_inv;
        let r_th = q_meas.scaled_axis();
        let innov = Vector6::new(p_meas.x, p_meas.y, p_meas.z, r_th.x, r_th.y, r_th.z);
        let dx: SVector<f64, 15> = k * innov;
        let expect = p0 - k * pht.transpose();
        let err = (ekf.cov - expect).amax() / expect.amax();
        assert!(err < 1e-12, "covariance: relative difference {err}");
        assert_eq!(ekf.cov, ekf.cov.transpose());
        let got_p = ekf.position();
        let err = (got_p - Vec3::new(dx[0], dx[1], dx[2])).amax() / dx.amax();
        assert!(err < 1e-12, "correction: relative difference {err}");
        let err = (ekf.velocity() - Vec3::new(dx[3], dx[4], dx[5])).amax() / dx.amax();
        assert!(err < 1e-12, "correction: relative difference {err}");
        // The gate's distance.
        let d2 = (innov.transpose() * s_inv * innov)[(0, 0)];
        let (l, inv) = {
            let mut s6 = [[0.0; 6]; 6];
            for a in 0..6 {
                for b in 0..6 {
                    s6[a][b] = s[(a, b)];
                }
            }
            cholesky6(&s6).expect("S is positive definite")
        };
        let u = whiten(&l, &inv, &core::array::from_fn(|i| innov[i]));
        let d2_chol: f64 = u.iter().map(|x| x * x).sum();
        assert!((d2_chol - d2).abs() < 1e-12 * d2, "{d2_chol} against {d2}");
    }

    /// A covariance whose S is not positive definite (or not finite) rejects the pose and
    /// changes nothing.
    #[test]
    fn a_pose_with_s_not_positive_definite_is_rejected() {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let mut ekf = Ekf::new(EkfParams::default());
            ekf.update_mocap(0.0, &Vec3::zeros(), &Quat::identity());
            ekf.cov[(7, 7)] = bad;
            let before = (ekf.position(), ekf.velocity(), ekf.cov);
            assert!(!ekf.update_mocap(0.0, &Vec3::new(1e-4, 0.0, 0.0), &Quat::identity()));
            assert_eq!(ekf.rejected_in_row(), 1);
            assert_eq!(ekf.position(), before.0);
            assert_eq!(ekf.velocity(), before.1);
            assert!(
                ekf.cov
                    .iter()
                    .zip(before.2.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
        let mut s = [[0.0; 6]; 6];
        for (k, row) in s.iter_mut().enumerate() {
            row[k] = 1.0;
        }
        s[4][3] = 1.0; // with s[3][3] = s[4][4] = 1: singular
        assert!(cholesky6(&s).is_none());
    }

    /// The block-sparse `Phi P Phi^T` into a new matrix, as it was computed before it was done in
    /// place.
    #[allow(clippy::needless_range_loop)]
    fn propagate_out_of_place(p: &Mat15, dt: f64, a: &Mat3, b: &Mat3, c: &Mat3) -> Mat15 {
        let p = &p.data.0;
        let mut m = *p;
        for (mj, pj) in m.iter_mut().zip(p.iter()) {
            for i in 0..3 {
                mj[i] = pj[i] + pj[3 + i] * dt;
                mj[3 + i] = pj[3 + i]
                    + (a[(i, 0)] * pj[6] + a[(i, 1)] * pj[7] + a[(i, 2)] * pj[8])
                    + (b[(i, 0)] * pj[9] + b[(i, 1)] * pj[10] + b[(i, 2)] * pj[11]);
                mj[6 + i] =
                    (c[(i, 0)] * pj[6] + c[(i, 1)] * pj[7] + c[(i, 2)] * pj[8]) - pj[12 + i] * dt;
            }
        }
        let mut out = m;
        for k in 0..3 {
            for i in 0..15 {
                out[k][i] = m[k][i] + m[3 + k][i] * dt;
                out[3 + k][i] = m[3 + k][i]
                    + (m[6][i] * a[(k, 0)] + m[7][i] * a[(k, 1)] + m[8][i] * a[(k, 2)])
                    + (m[9][i] * b[(k, 0)] + m[10][i] * b[(k, 1)] + m[11][i] * b[(k, 2)]);
                out[6 + k][i] = (m[6][i] * c[(k, 0)] + m[7][i] * c[(k, 1)] + m[8][i] * c[(k, 2)])
                    - m[12 + k][i] * dt;
            }
        }
        Mat15::from_data(nalgebra::ArrayStorage(out))
    }

    #[test]
    fn static_vehicle_learns_accelerometer_bias() {
        let mut ekf = Ekf::new(EkfParams::default());
        let bias = Vec3::new(0.08, -0.05, 0.03);
        ekf.update_mocap(0.0, &Vec3::new(1.0, 2.0, 3.0), &Quat::identity());
        let dt = 0.004;
        for k in 1..=5000 {
            let t = k as f64 * dt;
            ekf.predict(
                t,
                dt,
                &(Vec3::new(0.0, 0.0, GRAVITY) + bias),
                &Vec3::zeros(),
            );
            if k % 2 == 0 {
                ekf.update_mocap(t, &Vec3::new(1.0, 2.0, 3.0), &Quat::identity());
            }
        }
        assert!(
            (ekf.accel_bias() - bias).norm() < 0.01,
            "b_a = {:?}",
            ekf.accel_bias()
        );
        assert!((ekf.position() - Vec3::new(1.0, 2.0, 3.0)).norm() < 1e-3);
    }

    /// The history's lazy correction gives every stored state the very numbers of correcting all
    /// of them on every pose, also when poses outnumber the IMU samples (the flush).
    /// The search for the stored state nearest a capture time, with its skip of the older
    /// states of the sorted stretch, finds the very state of the scan of all of them: times
    /// falling from the newest, a first stored state later than the IMU's (a pose captured
    /// after the sample), equal times, and capture times of every kind (between the states,
    /// before and after all of them, NaN and the infinities).
    #[test]
    fn nearest_state_is_the_one_of_the_full_scan() {
        fn scan(ekf: &Ekf, t: f64) -> Option<usize> {
            let mut best = None;
            let mut best_dt = libm::fabs(ekf.t - t);
            for k in 0..ekf.len {
                let i = (ekf.head + HISTORY - 1 - k) % HISTORY;
                let d = libm::fabs(ekf.history[i].t - t);
                if d < best_dt {
                    best = Some(i);
                    best_dt = d;
                }
            }
            best
        }
        let mut ekf = Ekf::new(EkfParams::default());
        ekf.update_mocap(0.05, &Vec3::zeros(), &Quat::identity());
        let mut queries = std::vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, 1e9];
        let mut checked = 0;
        for step in 0..80u32 {
            // From the 20th sample on, every fifth one repeats its predecessor's time.
            let t = 0.01 + 0.004 * f64::from(step)
                - if step >= 20 && step % 5 == 0 {
                    0.004
                } else {
                    0.0
                };
            ekf.push_history_at(t);
            for k in 0..=ekf.len {
                let i = (ekf.head + HISTORY - k) % HISTORY;
                let tk = ekf.history[i].t;
                queries.extend([tk, tk + 0.001, tk - 0.001, tk + 0.002, tk - 0.002]);
            }
            for &q in &queries {
                let got = ekf.snapshot_at(q);
                let want = match scan(&ekf, q) {
                    Some(i) => ekf.history[i].t,
                    None => ekf.t,
                };
                assert_eq!(got.t.to_bits(), want.to_bits(), "query {q} at step {step}");
                checked += 1;
            }
            queries.truncate(5);
        }
        assert!(checked > 10_000);
    }

    #[test]
    fn lazy_history_matches_correcting_every_state() {
        let mut ekf = Ekf::new(EkfParams::default());
        ekf.update_mocap(0.0, &Vec3::zeros(), &Quat::identity());
        // The stored states corrected on every pose, oldest first.
        let mut eager: std::vec::Vec<Snapshot> = std::vec![ekf.history[0]];
        let mut t = 0.0;
        let mut checked = 0;
        for step in 0..400u32 {
            let f = f64::from(step);
            // Bursts of poses without an IMU sample between them from step 200 to 260.
            if !(200..260).contains(&step) {
                t += 0.004;
                let accel = Vec3::new(0.1 * libm::sin(f), -0.2, GRAVITY + 0.05 * libm::cos(f));
                ekf.predict(t, 0.004, &accel, &Vec3::new(0.01, -0.02, 0.03));
                eager.push(ekf.history[(ekf.head + HISTORY - 1) % HISTORY]);
                if eager.len() > HISTORY {
                    eager.remove(0);
                }
            }
            if step % 3 == 0 || (200..260).contains(&step) {
                let made = ekf.corrections_made;
                let p = Vec3::new(1e-4 * libm::sin(0.3 * f), 2e-4, -1e-4 * libm::cos(f));
                let q = Quat::from_scaled_axis(Vec3::new(1e-3 * libm::sin(f), 5e-4, -2e-4));
                ekf.update_mocap(t - 0.012, &p, &q);
                if ekf.corrections_made != made {
                    let c = ekf.corrections[made as usize % CORRECTIONS];
                    for s in eager.iter_mut() {
                        s.p += c.dp;
                        s.q *= c.dth;
                    }
                }
            }
            assert_eq!(ekf.len, eager.len());
            for (k, e) in eager.iter().rev().enumerate() {
                let mut s = ekf.history[(ekf.head + HISTORY - 1 - k) % HISTORY];
                catch_up(&mut s, &ekf.corrections, ekf.corrections_made);
                assert_eq!(s.t.to_bits(), e.t.to_bits());
                for i in 0..3 {
                    assert_eq!(s.p[i].to_bits(), e.p[i].to_bits(), "step {step}, state {k}");
                }
                for i in 0..4 {
                    assert_eq!(s.q.coords[i].to_bits(), e.q.coords[i].to_bits());
                }
                checked += 1;
            }
        }
        assert!(ekf.corrections_made > 150, "{}", ekf.corrections_made);
        assert!(checked > 10_000);
    }

    #[test]
    fn wild_pose_is_rejected() {
        let mut ekf = Ekf::new(EkfParams::default());
        ekf.update_mocap(0.0, &Vec3::zeros(), &Quat::identity());
        ekf.predict(0.004, 0.004, &Vec3::new(0.0, 0.0, GRAVITY), &Vec3::zeros());
        assert!(!ekf.update_mocap(0.004, &Vec3::new(3.0, 0.0, 0.0), &Quat::identity()));
        assert!(!ekf.update_mocap(0.004, &Vec3::new(f64::NAN, 0.0, 0.0), &Quat::identity()));
        assert_eq!(ekf.rejected_in_row(), 2);
        // The same far pose again and again: the filter gives in and re-anchors on it.
        let mut accepted = false;
        for _ in 0..10 {
            accepted = ekf.update_mocap(0.004, &Vec3::new(3.0, 0.0, 0.0), &Quat::identity());
        }
        assert!(accepted && ekf.resets() == 1);
        assert!((ekf.position().x - 3.0).abs() < 1e-9);
    }
}
