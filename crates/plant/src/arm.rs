//! The paper's horizontal two-link planar arm (Table 1), each joint driven by a motor
//! through a gear ratio `N`, with LuGre friction on the motor shafts.
//!
//! ## Model (joint side, SI)
//! ```text
//! M(q) q'' + C(q, q') q' + F(q', z) = tau_joint + d(t),   tau_joint,i = N_i tau_motor,i
//! M11 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2) + N1^2 Jr1
//! M12 = M21 = I2 + m2 (lc2^2 + l1 lc2 cos q2)
//! M22 = I2 + m2 lc2^2 + N2^2 Jr2
//! h = m2 l1 lc2 sin q2
//! C = [[-h q2', -h (q1' + q2')], [h q1', 0]]          (M' - 2C is skew-symmetric)
//! F_i = N_i F_LuGre,i(v_i, z_i),  v_i = N_i q_i'     (friction acts on the motor shaft)
//! ```
//! `q1` is the angle of link 1 from the base x axis, `q2` the angle of link 2 relative
//! to link 1 (both counter-clockwise). The plane is horizontal: no gravity. The
//! reflected rotor inertia `N^2 Jr` is added on the diagonal only (the usual
//! gear-drive simplification: the rotor's own rotation with the link it sits on,
//! `Jr q'`, is neglected against `N^2 Jr`, a factor `N^2 = 2500` smaller). Motor masses
//! are taken to be inside Table 1's link data.
//!
//! ## Integration
//! State `[q1, q2, q1', q2']` by classic RK4 with `substeps` steps per `advance`; the
//! bristle states `z` are part of the plant state but advanced by the exact exponential
//! update of [`crate::lugre`], once per sub-step, at a held motor velocity `v`.
//! Over the sub-step the bristle friction `B = sigma0 mean(z) + sigma1 mean(z')` is a
//! constant input to RK4, while the viscous part `N^2 sigma2 q'` is evaluated at each
//! RK4 stage. The held `v` is not the start value (first order, and an explicit
//! treatment of a stiff bristle spring that chatters and creeps through stiction) but
//! the solution of a theta-method balance over the sub-step, see
//! `TwoLinkArm::bristle_substep`: theta ~ 1/2 (implicit midpoint, second order) for
//! the paper's soft bristles, theta -> 1 (backward Euler, L-stable) for stiff ones.
//! Sine/step disturbances are evaluated at the RK4 stage times, random ones held per
//! `advance`.
//!
//! Why not `z` inside RK4: with a stiff set (sigma0 = 1e5 N m/rad) the bristle
//! eigenvalue `sigma0 |v| / s(v)` is ~1e8 1/s and RK4 would need sub-steps of ~10 ns;
//! the exponential update is stable at any step and keeps `|z| <= Fs/sigma0`.
//!
//! Measured (tests): with the paper's friction the joint angles after 1 s agree with a
//! 64-sub-step run to 2.4e-6 rad at the default 4 sub-steps (about 1 um at the tool),
//! and successive halvings shrink the difference ~4x; a joint held below breakaway by a
//! stiff set moves 2e-8 rad in 1 s.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::Plant;
use crate::clock::SimClock;
use crate::disturbance::{Disturbance, DisturbanceSource};
use crate::error::{PlantError, check_finite, check_non_negative, check_positive};
use crate::lugre::{BristleStep, LuGre, LuGreParams, bristle_step};
use crate::rk4::rk4_step_with_k1;

/// Geometry and mass of one link.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    /// Joint-to-joint (or joint-to-tool) length, m. `> 0`.
    pub length_m: f64,
    /// Mass, kg. `>= 0`.
    pub mass_kg: f64,
    /// Distance of the centre of mass from the link's proximal joint, along the link, m.
    pub com_m: f64,
    /// Inertia about the centre of mass (axis normal to the plane), kg m^2. `>= 0`.
    pub inertia_kg_m2: f64,
}

impl LinkParams {
    /// Table 1, link 1: 0.24 m, 2.35 kg, COM 0.1557 m, 0.01238 kg m^2.
    pub fn paper_link1() -> Self {
        Self {
            length_m: 0.24,
            mass_kg: 2.35,
            com_m: 0.1557,
            inertia_kg_m2: 0.01238,
        }
    }

    /// Table 1, link 2: 0.16 m, 0.751 kg, COM 0.0981 m, 0.00187 kg m^2.
    pub fn paper_link2() -> Self {
        Self {
            length_m: 0.16,
            mass_kg: 0.751,
            com_m: 0.0981,
            inertia_kg_m2: 0.00187,
        }
    }

    /// Check every field; the error names the field.
    pub fn validate(&self) -> Result<(), PlantError> {
        check_positive("length_m", self.length_m)?;
        check_non_negative("mass_kg", self.mass_kg)?;
        check_finite("com_m", self.com_m)?;
        check_non_negative("inertia_kg_m2", self.inertia_kg_m2)
    }
}

/// The drive of one joint: motor rotor and transmission (and the motor-side friction).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct DriveParams {
    /// Gear ratio `N`, motor rad per joint rad. `> 0` (1 = direct drive).
    pub gear_ratio: f64,
    /// Motor rotor inertia `Jr`, kg m^2 (motor side). `>= 0`. Reflected as `N^2 Jr`.
    pub rotor_inertia_kg_m2: f64,
    /// LuGre friction on the MOTOR shaft (motor-side units), or none. At the joint it
    /// is `N F(N q')`.
    #[serde(default)]
    pub friction: Option<LuGreParams>,
}

impl DriveParams {
    /// Joint 1: N = 50, MHMD042 (400 W) rotor 0.67e-4 kg m^2, Table 2 joint-1 friction.
    pub fn paper_joint1() -> Self {
        Self {
            gear_ratio: 50.0,
            rotor_inertia_kg_m2: 0.67e-4,
            friction: Some(LuGreParams::paper_joint1()),
        }
    }

    /// Joint 2: N = 50, MHMD022 (200 W) rotor 0.42e-4 kg m^2, Table 2 joint-2 friction.
    pub fn paper_joint2() -> Self {
        Self {
            gear_ratio: 50.0,
            rotor_inertia_kg_m2: 0.42e-4,
            friction: Some(LuGreParams::paper_joint2()),
        }
    }

    /// Check every field; the error names the field.
    pub fn validate(&self) -> Result<(), PlantError> {
        check_positive("gear_ratio", self.gear_ratio)?;
        check_non_negative("rotor_inertia_kg_m2", self.rotor_inertia_kg_m2)?;
        if let Some(f) = &self.friction {
            f.validate().map_err(|e| e.within("friction"))?;
        }
        Ok(())
    }

    /// Reflected rotor inertia at the joint, `N^2 Jr`, kg m^2.
    pub fn reflected_inertia_kg_m2(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.rotor_inertia_kg_m2
    }
}

/// Which of the two inverse-kinematics solutions to take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Elbow {
    /// `q2 <= 0`: reaching along +x, the elbow lies above the base-tool line.
    Up,
    /// `q2 >= 0`: reaching along +x, the elbow lies below the base-tool line.
    Down,
}

impl Elbow {
    /// The elbow configuration a joint angle `q2_rad` belongs to (`q2 = 0` counts as Down).
    pub fn of(q2_rad: f64) -> Self {
        if q2_rad < 0.0 { Elbow::Up } else { Elbow::Down }
    }
}

/// Inverse kinematics failed.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// The point is outside the annulus the tool can reach.
    #[error(
        "point at {distance_m} m from the base is unreachable (reach {min_reach_m}..{max_reach_m} m)"
    )]
    Unreachable {
        /// Distance of the target from the base, m.
        distance_m: f64,
        /// Smallest reachable distance `|l1 - l2|`, m.
        min_reach_m: f64,
        /// Largest reachable distance `l1 + l2`, m.
        max_reach_m: f64,
    },
    /// A target coordinate is NaN or infinite.
    #[error("target point is not finite")]
    NonFinite,
}

/// Parameters of the whole arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Links 1 (base) and 2 (tool).
    pub links: [LinkParams; 2],
    /// Drives of joints 1 and 2.
    pub drives: [DriveParams; 2],
}

/// Inertia constants of the arm: `M11 = a + 2 b cos q2`, `M12 = d + b cos q2`,
/// `M22 = e` (rotor inertias included), `h = b sin q2`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct InertiaConsts {
    a: f64,
    b: f64,
    d: f64,
    e: f64,
}

impl ArmParams {
    /// The paper's arm (Table 1) with this project's transmission: N = 50 on both joints,
    /// rotor inertias 0.67e-4 (joint 1, MHMD042) and 0.42e-4 kg m^2 (joint 2, MHMD022),
    /// Table 2 friction on the motor shafts.
    pub fn paper() -> Self {
        Self {
            links: [LinkParams::paper_link1(), LinkParams::paper_link2()],
            drives: [DriveParams::paper_joint1(), DriveParams::paper_joint2()],
        }
    }

    /// The same arm without friction (for energy checks and nominal models).
    pub fn without_friction(mut self) -> Self {
        self.drives[0].friction = None;
        self.drives[1].friction = None;
        self
    }

    /// Check every field; the error names the field, e.g. `links[1].mass_kg`.
    pub fn validate(&self) -> Result<(), PlantError> {
        for (i, l) in self.links.iter().enumerate() {
            l.validate().map_err(|e| e.within(&format!("links[{i}]")))?;
        }
        for (i, d) in self.drives.iter().enumerate() {
            d.validate()
                .map_err(|e| e.within(&format!("drives[{i}]")))?;
        }
        // M(q) must be positive definite for every q2 (the q2 = 0 and pi extremes are
        // the worst case of the determinant, which is monotone in cos^2 q2).
        let k = self.inertia_consts();
        for c2 in [1.0_f64, -1.0, 0.0] {
            let m11 = k.a + 2.0 * k.b * c2;
            let m12 = k.d + k.b * c2;
            let det = m11 * k.e - m12 * m12;
            if !(m11 > 0.0 && det > 0.0) {
                return Err(PlantError::invalid(
                    "links",
                    format!(
                        "the mass matrix is not positive definite (M11 = {m11}, det = {det} at cos q2 = {c2}); give the links or rotors inertia"
                    ),
                ));
            }
        }
        Ok(())
    }

    fn inertia_consts(&self) -> InertiaConsts {
        let [l1, l2] = &self.links;
        let b = l2.mass_kg * l1.length_m * l2.com_m;
        let d = l2.inertia_kg_m2 + l2.mass_kg * l2.com_m * l2.com_m;
        let a = l1.inertia_kg_m2
            + l1.mass_kg * l1.com_m * l1.com_m
            + d
            + l2.mass_kg * l1.length_m * l1.length_m
            + self.drives[0].reflected_inertia_kg_m2();
        let e = d + self.drives[1].reflected_inertia_kg_m2();
        InertiaConsts { a, b, d, e }
    }

    /// Joint-side mass matrix `M(q)`, kg m^2, including the reflected rotor inertia
    /// `N^2 Jr` on the diagonal.
    pub fn mass_matrix(&self, q_rad: [f64; 2]) -> [[f64; 2]; 2] {
        let k = self.inertia_consts();
        let c2 = q_rad[1].cos();
        let m12 = k.d + k.b * c2;
        [[k.a + 2.0 * k.b * c2, m12], [m12, k.e]]
    }

    /// Coriolis/centrifugal matrix `C(q, q')`, N m s/rad, the Christoffel form (so that
    /// `M' - 2C` is skew-symmetric).
    pub fn coriolis_matrix(&self, q_rad: [f64; 2], qd_rad_s: [f64; 2]) -> [[f64; 2]; 2] {
        let h = self.inertia_consts().b * q_rad[1].sin();
        [
            [-h * qd_rad_s[1], -h * (qd_rad_s[0] + qd_rad_s[1])],
            [h * qd_rad_s[0], 0.0],
        ]
    }

    /// Joint accelerations `q'' = M^-1 (tau - C q')`, rad/s^2, without friction or
    /// disturbance. `tau_joint_nm` are joint-side torques.
    pub fn forward_dynamics(
        &self,
        q_rad: [f64; 2],
        qd_rad_s: [f64; 2],
        tau_joint_nm: [f64; 2],
    ) -> [f64; 2] {
        let k = self.inertia_consts();
        let (s2, c2) = q_rad[1].sin_cos();
        accel(&k, s2, c2, qd_rad_s, tau_joint_nm)
    }

    /// Kinetic energy `q'^T M q' / 2`, J.
    pub fn kinetic_energy_j(&self, q_rad: [f64; 2], qd_rad_s: [f64; 2]) -> f64 {
        let m = self.mass_matrix(q_rad);
        let [w1, w2] = qd_rad_s;
        0.5 * (m[0][0] * w1 * w1 + 2.0 * m[0][1] * w1 * w2 + m[1][1] * w2 * w2)
    }

    /// Tool point `[x_m, y_m]` (end of link 2), base joint at the origin.
    pub fn forward_kinematics(&self, q_rad: [f64; 2]) -> [f64; 2] {
        let (l1, l2) = (self.links[0].length_m, self.links[1].length_m);
        let (s1, c1) = q_rad[0].sin_cos();
        let (s12, c12) = (q_rad[0] + q_rad[1]).sin_cos();
        [l1 * c1 + l2 * c12, l1 * s1 + l2 * s12]
    }

    /// Jacobian `d(x, y)/d(q1, q2)` of the tool point, m/rad (row = coordinate).
    pub fn jacobian(&self, q_rad: [f64; 2]) -> [[f64; 2]; 2] {
        let (l1, l2) = (self.links[0].length_m, self.links[1].length_m);
        let (s1, c1) = q_rad[0].sin_cos();
        let (s12, c12) = (q_rad[0] + q_rad[1]).sin_cos();
        [
            [-l1 * s1 - l2 * s12, -l2 * s12],
            [l1 * c1 + l2 * c12, l2 * c12],
        ]
    }

    /// Reachable distances from the base, `(|l1 - l2|, l1 + l2)`, m.
    pub fn reach_m(&self) -> (f64, f64) {
        let (l1, l2) = (self.links[0].length_m, self.links[1].length_m);
        ((l1 - l2).abs(), l1 + l2)
    }

    /// Joint angles placing the tool at `p_m = [x, y]`, with the chosen elbow.
    /// `q1` in `(-pi, pi]`, `q2` in `[-pi, pi]` (sign fixed by `elbow`).
    /// Points outside the reachable annulus (beyond a 1e-12 relative rounding margin,
    /// which is clamped onto the boundary) give [`KinematicsError::Unreachable`].
    pub fn inverse_kinematics(
        &self,
        p_m: [f64; 2],
        elbow: Elbow,
    ) -> Result<[f64; 2], KinematicsError> {
        let [x, y] = p_m;
        if !(x.is_finite() && y.is_finite()) {
            return Err(KinematicsError::NonFinite);
        }
        let (l1, l2) = (self.links[0].length_m, self.links[1].length_m);
        let r2 = x * x + y * y;
        // Law of cosines for the elbow angle.
        let cos_q2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        const MARGIN: f64 = 1e-12;
        if cos_q2.is_nan() || cos_q2.abs() > 1.0 + MARGIN {
            let (min_reach_m, max_reach_m) = self.reach_m();
            return Err(KinematicsError::Unreachable {
                distance_m: r2.sqrt(),
                min_reach_m,
                max_reach_m,
            });
        }
        let cos_q2 = cos_q2.clamp(-1.0, 1.0);
        let sin_abs = (1.0 - cos_q2 * cos_q2).max(0.0).sqrt();
        let sin_q2 = match elbow {
            Elbow::Down => sin_abs,
            Elbow::Up => -sin_abs,
        };
        let q2 = sin_q2.atan2(cos_q2);
        let q1 = y.atan2(x) - (l2 * sin_q2).atan2(l1 + l2 * cos_q2);
        Ok([wrap_pi(q1), q2])
    }
}

/// Wrap an angle into `(-pi, pi]`.
fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a - TAU * ((a + PI) / TAU).floor();
    if w <= -PI { w + TAU } else { w }
}

/// `M^-1 (tau - C q')` with the 2x2 inverse written out (no allocation, no library).
#[inline(always)]
fn accel(k: &InertiaConsts, s2: f64, c2: f64, qd: [f64; 2], tau: [f64; 2]) -> [f64; 2] {
    let m11 = k.a + 2.0 * k.b * c2;
    let m12 = k.d + k.b * c2;
    let m22 = k.e;
    let h = k.b * s2;
    // tau - C q' = tau + [h (2 q1' q2' + q2'^2), -h q1'^2]
    let r1 = tau[0] + h * qd[1] * (2.0 * qd[0] + qd[1]);
    let r2 = tau[1] - h * qd[0] * qd[0];
    let inv_det = 1.0 / (m11 * m22 - m12 * m12);
    [
        (m22 * r1 - m12 * r2) * inv_det,
        (m11 * r2 - m12 * r1) * inv_det,
    ]
}

/// `M^-1` and the joint torque balance without the bristle friction,
/// `R = tau + d - C q' - N^2 sigma2 q'`, at one state.
#[inline(always)]
fn inverse_and_rhs(
    k: &InertiaConsts,
    s2: f64,
    c2: f64,
    qd: [f64; 2],
    tau: [f64; 2],
    d: [f64; 2],
    visc: [f64; 2],
) -> ([[f64; 2]; 2], [f64; 2]) {
    let m11 = k.a + 2.0 * k.b * c2;
    let m12 = k.d + k.b * c2;
    let m22 = k.e;
    let inv_det = 1.0 / (m11 * m22 - m12 * m12);
    let minv = [
        [m22 * inv_det, -m12 * inv_det],
        [-m12 * inv_det, m11 * inv_det],
    ];
    let h = k.b * s2;
    let r = [
        tau[0] + d[0] + h * qd[1] * (2.0 * qd[0] + qd[1]) - visc[0] * qd[0],
        tau[1] + d[1] - h * qd[0] * qd[0] - visc[1] * qd[1],
    ];
    (minv, r)
}

/// The two-link arm plant.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoLinkArm {
    params: ArmParams,
    k: InertiaConsts,
    gear: [f64; 2],
    /// Joint-side viscous coefficient `N^2 sigma2`, N m s/rad.
    viscous_joint: [f64; 2],
    friction: [Option<LuGre>; 2],
    disturbance: [DisturbanceSource; 2],
    any_disturbance: bool,
    substeps: u32,
    clock: SimClock,
    time_s: f64,
    q_rad: [f64; 2],
    qd_rad_s: [f64; 2],
    non_finite_inputs: u64,
}

impl TwoLinkArm {
    /// Default RK4 sub-steps per `advance`: 4, i.e. 250 us at the 1 kHz loop. With the
    /// paper's parameters the fastest mode (the LuGre bristle spring `N^2 sigma0` on the
    /// joint inertia, ~40 rad/s; the `N^2 sigma1` damping, ~100 1/s) is resolved to
    /// `w h` ~ 0.03.
    pub const DEFAULT_SUBSTEPS: u32 = 4;

    /// An arm at rest at `q = 0`, relaxed bristles. `disturbance[i]` acts at joint `i`.
    pub fn new(
        params: ArmParams,
        disturbance: [Disturbance; 2],
        substeps: u32,
    ) -> Result<Self, PlantError> {
        params.validate()?;
        crate::check_substeps(substeps)?;
        let d0 = DisturbanceSource::new(disturbance[0]).map_err(|e| e.within("disturbance[0]"))?;
        let d1 = DisturbanceSource::new(disturbance[1]).map_err(|e| e.within("disturbance[1]"))?;
        let gear = [params.drives[0].gear_ratio, params.drives[1].gear_ratio];
        let visc = |i: usize| {
            params.drives[i]
                .friction
                .map_or(0.0, |f| gear[i] * gear[i] * f.sigma2_nm_s_per_rad)
        };
        Ok(Self {
            params,
            k: params.inertia_consts(),
            gear,
            viscous_joint: [visc(0), visc(1)],
            friction: [
                params.drives[0].friction.map(LuGre::new),
                params.drives[1].friction.map(LuGre::new),
            ],
            any_disturbance: !(d0.is_none() && d1.is_none()),
            disturbance: [d0, d1],
            substeps,
            clock: SimClock::default(),
            time_s: 0.0,
            q_rad: [0.0; 2],
            qd_rad_s: [0.0; 2],
            non_finite_inputs: 0,
        })
    }

    /// Set joint angles (rad) and velocities (rad/s); bristle states are kept.
    /// Ignored if any value is non-finite.
    pub fn set_state(&mut self, q_rad: [f64; 2], qd_rad_s: [f64; 2]) {
        if q_rad.iter().chain(&qd_rad_s).all(|v| v.is_finite()) {
            self.q_rad = q_rad;
            self.qd_rad_s = qd_rad_s;
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// RK4 sub-steps per `advance`.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Joint angles, rad.
    pub fn q_rad(&self) -> [f64; 2] {
        self.q_rad
    }

    /// Joint velocities, rad/s.
    pub fn qd_rad_s(&self) -> [f64; 2] {
        self.qd_rad_s
    }

    /// True tool point `[x_m, y_m]`. Evaluation only.
    pub fn tool_position_m(&self) -> [f64; 2] {
        self.params.forward_kinematics(self.q_rad)
    }

    /// Bristle deflection of axis `axis`, rad on the MOTOR shaft (0 without friction or
    /// for an axis out of range).
    pub fn bristle_z_rad(&self, axis: usize) -> f64 {
        self.friction
            .get(axis)
            .and_then(|f| f.as_ref())
            .map_or(0.0, LuGre::z_rad)
    }

    /// Set the bristle deflection of `axis`, rad (motor shaft; clamped to `+-Fs/sigma0`).
    pub fn set_bristle_z_rad(&mut self, axis: usize, z_rad: f64) {
        if let Some(Some(f)) = self.friction.get_mut(axis) {
            f.set_z_rad(z_rad);
        }
    }

    /// How many `advance` calls got a non-finite torque (applied as 0), a non-finite or
    /// non-positive `dt` (ignored), or produced a non-finite state (step rejected, state
    /// kept). Non-zero means the caller has a bug.
    pub fn non_finite_inputs(&self) -> u64 {
        self.non_finite_inputs
    }
}

/// Most Gauss-Seidel sweeps over the two axes in the implicit friction solve.
const MAX_SWEEPS: usize = 8;
/// Most safeguarded-Newton iterations per axis and sweep.
const MAX_NEWTON: usize = 80;

impl TwoLinkArm {
    /// Advance the bristle states over one sub-step and return the joint-side bristle
    /// friction `N_i B_i` (N m) to hold over it.
    ///
    /// The held motor velocities `v` solve the theta-method balance over the sub-step
    /// ```text
    /// v = v0 + Theta (w - G B(v)),   w = h N M^-1 R0,   G = h N M^-1 N
    /// ```
    /// where `R0` is every other joint torque at the sub-step start (input,
    /// disturbance, Coriolis, viscous) and `B(v)` the exact-update bristle force.
    /// `theta_i = 1/2 + rho_i / (2 (1 + rho_i))` with `rho_i = G_ii max(B'_i(v0), 0)`,
    /// the friction's stiffness measured in sub-steps: for the paper's set
    /// `rho ~ 0.03` and `theta ~ 1/2` (implicit midpoint, second order, since
    /// `theta - 1/2 = O(h)`); for a stiff set `rho >> 1`, `theta -> 1` (backward Euler,
    /// L-stable: the stiff stick-phase spring is damped, neither ringing nor creeping).
    ///
    /// Solution: one coupled linearised (Newton) step from `v0`, then Gauss-Seidel
    /// sweeps of a bracketed Newton iteration per axis. The bracket always exists
    /// because `|B| <= Fs (1 + 2 sigma1 / (sigma0 h))` is bounded, so the solve never
    /// fails; bisection takes over where Newton would leave it (the steep bristle
    /// sigmoid around `v = 0` of a stiff set). The exact update at the solved `v` gives
    /// `z`, so `|z| <= Fs/sigma0` holds whatever `v` is.
    #[inline]
    fn bristle_substep(
        &self,
        friction: &mut [Option<LuGre>; 2],
        minv: &[[f64; 2]; 2],
        r: &[f64; 2],
        qd0: [f64; 2],
        h: f64,
    ) -> [f64; 2] {
        let n = self.gear;
        let w = [
            h * n[0] * (minv[0][0] * r[0] + minv[0][1] * r[1]),
            h * n[1] * (minv[1][0] * r[0] + minv[1][1] * r[1]),
        ];
        let g = [
            [h * n[0] * minv[0][0] * n[0], h * n[0] * minv[0][1] * n[1]],
            [h * n[1] * minv[1][0] * n[0], h * n[1] * minv[1][1] * n[1]],
        ];
        let v0 = [n[0] * qd0[0], n[1] * qd0[1]];
        let has = [friction[0].is_some(), friction[1].is_some()];
        let eval = |f: &Option<LuGre>, v: f64| -> BristleStep {
            match f {
                Some(f) => bristle_step(f.params(), f.z_rad(), v, h),
                None => BristleStep {
                    z_end_rad: 0.0,
                    bristle_nm: 0.0,
                    slope_nm_s_per_rad: 0.0,
                },
            }
        };
        let at_v0 = [eval(&friction[0], v0[0]), eval(&friction[1], v0[1])];
        let mut theta = [0.5; 2];
        let mut slope = [0.0; 2];
        for i in 0..2 {
            slope[i] = at_v0[i].slope_nm_s_per_rad.max(0.0);
            let rho = g[i][i] * slope[i];
            theta[i] = 0.5 + 0.5 * rho / (1.0 + rho);
        }
        // Coupled linearised step: (I + Theta G D) dv = Theta (w - G B(v0)). With
        // Theta, D >= 0 diagonal and G SPD its eigenvalues are >= 1: always solvable.
        let b0 = [at_v0[0].bristle_nm, at_v0[1].bristle_nm];
        let rhs = [
            theta[0] * (w[0] - g[0][0] * b0[0] - g[0][1] * b0[1]),
            theta[1] * (w[1] - g[1][0] * b0[0] - g[1][1] * b0[1]),
        ];
        let l11 = 1.0 + theta[0] * g[0][0] * slope[0];
        let l12 = theta[0] * g[0][1] * slope[1];
        let l21 = theta[1] * g[1][0] * slope[0];
        let l22 = 1.0 + theta[1] * g[1][1] * slope[1];
        let inv_l = 1.0 / (l11 * l22 - l12 * l21);
        let mut v = [
            v0[0] + (l22 * rhs[0] - l12 * rhs[1]) * inv_l,
            v0[1] + (l11 * rhs[1] - l21 * rhs[0]) * inv_l,
        ];
        let mut cur = [eval(&friction[0], v[0]), eval(&friction[1], v[1])];
        // Gauss-Seidel refinement of the nonlinear balance, axis by axis.
        for _sweep in 0..MAX_SWEEPS {
            let mut moved = false;
            for i in 0..2 {
                let Some(f) = &friction[i] else { continue };
                let j = 1 - i;
                let p = f.params();
                let tg = theta[i] * g[i][i];
                let c = v0[i] + theta[i] * (w[i] - g[i][j] * cur[j].bristle_nm);
                let b_max =
                    p.stiction_nm * (1.0 + 2.0 * p.sigma1_nm_s_per_rad / (p.sigma0_nm_per_rad * h));
                let (mut lo, mut hi) = (c - tg * b_max, c + tg * b_max);
                let tol = 1e-7 * (v[i].abs() + v0[i].abs())
                    + 1e-12 * p.stiction_nm / (p.sigma0_nm_per_rad * h);
                let start = v[i];
                for _ in 0..MAX_NEWTON {
                    let phi = v[i] - c + tg * cur[i].bristle_nm;
                    if phi < 0.0 {
                        lo = lo.max(v[i]);
                    } else {
                        hi = hi.min(v[i]);
                    }
                    let dphi = 1.0 + tg * cur[i].slope_nm_s_per_rad;
                    let newton = if dphi > 0.0 {
                        v[i] - phi / dphi
                    } else {
                        f64::NAN
                    };
                    if newton.is_finite() && (newton - v[i]).abs() <= tol {
                        break;
                    }
                    let next = if newton > lo && newton < hi {
                        newton
                    } else {
                        0.5 * (lo + hi)
                    };
                    if hi - lo <= tol || next == v[i] {
                        break;
                    }
                    v[i] = next;
                    cur[i] = eval(&friction[i], v[i]);
                }
                if (v[i] - start).abs() > tol {
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        let mut out = [0.0; 2];
        for i in 0..2 {
            if has[i] {
                if let Some(f) = &mut friction[i] {
                    f.set_z_unchecked(cur[i].z_end_rad);
                }
                out[i] = n[i] * cur[i].bristle_nm;
            }
        }
        out
    }
}

impl Plant for TwoLinkArm {
    fn axes(&self) -> usize {
        2
    }

    fn advance(&mut self, dt_s: f64, motor_torque_nm: &[f64]) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            self.non_finite_inputs += 1;
            return;
        }
        let mut tau_joint = [0.0; 2];
        for (i, t) in tau_joint.iter_mut().enumerate() {
            let tm = motor_torque_nm.get(i).copied().unwrap_or(0.0);
            if tm.is_finite() {
                *t = self.gear[i] * tm;
            } else {
                self.non_finite_inputs += 1;
            }
        }
        let h = dt_s / f64::from(self.substeps);
        let t0 = self.time_s;
        let mut x = [
            self.q_rad[0],
            self.q_rad[1],
            self.qd_rad_s[0],
            self.qd_rad_s[1],
        ];
        let t0_d = self.time_s;
        let mut samplers = [
            self.disturbance[0].sampler_cached(t0_d, 0.5 * h),
            self.disturbance[1].sampler_cached(t0_d, 0.5 * h),
        ];
        let mut friction = self.friction;
        let has_friction = friction.iter().any(Option::is_some);
        let k = &self.k;
        let visc = self.viscous_joint;
        let any_d = self.any_disturbance;
        // Disturbance at the RK4 stage times t0 + j h/2 (start, mid for stages 2 and
        // 3, end = next start): each distinct time sampled once, sines by recurrence
        // (the samplers above).
        let mut sample = || {
            if any_d {
                [samplers[0].next_nm(), samplers[1].next_nm()]
            } else {
                [0.0; 2]
            }
        };
        let mut d_start = sample();
        for step in 0..self.substeps {
            let t_start = t0 + f64::from(step) * h;
            let t_mid = t_start + 0.5 * h;
            let d_mid = sample();
            let d_end = sample();
            let qd0 = [x[2], x[3]];
            let (s2, c2) = x[1].sin_cos();
            let (minv, r0) = inverse_and_rhs(k, s2, c2, qd0, tau_joint, d_start, visc);
            let bristle = if has_friction {
                self.bristle_substep(&mut friction, &minv, &r0, qd0, h)
            } else {
                [0.0; 2]
            };
            let f0 = [r0[0] - bristle[0], r0[1] - bristle[1]];
            let k1 = [
                qd0[0],
                qd0[1],
                minv[0][0] * f0[0] + minv[0][1] * f0[1],
                minv[1][0] * f0[0] + minv[1][1] * f0[1],
            ];
            let base = [tau_joint[0] - bristle[0], tau_joint[1] - bristle[1]];
            x = rk4_step_with_k1(
                |t, x| {
                    let d = if t > t_mid { d_end } else { d_mid };
                    let qd = [x[2], x[3]];
                    let tau = [
                        base[0] - visc[0] * qd[0] + d[0],
                        base[1] - visc[1] * qd[1] + d[1],
                    ];
                    let (s2, c2) = x[1].sin_cos();
                    let a = accel(k, s2, c2, qd, tau);
                    [qd[0], qd[1], a[0], a[1]]
                },
                t_start,
                &x,
                &k1,
                h,
            );
            d_start = d_end;
        }
        let ok = x.iter().all(|v| v.is_finite())
            && friction
                .iter()
                .all(|f| f.as_ref().is_none_or(|f| f.z_rad().is_finite()));
        if ok {
            self.q_rad = [x[0], x[1]];
            self.qd_rad_s = [x[2], x[3]];
            self.friction = friction;
        } else {
            self.non_finite_inputs += 1;
        }
        self.clock.advance(dt_s);
        self.time_s = self.clock.now_s();
        for d in &mut self.disturbance {
            d.end_tick(dt_s);
        }
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn motor_angle_rad(&self, axis: usize) -> f64 {
        if axis < 2 {
            self.gear[axis] * self.q_rad[axis]
        } else {
            0.0
        }
    }

    fn joint_position_rad(&self, axis: usize) -> f64 {
        self.q_rad.get(axis).copied().unwrap_or(0.0)
    }

    fn joint_velocity_rad_s(&self, axis: usize) -> f64 {
        self.qd_rad_s.get(axis).copied().unwrap_or(0.0)
    }

    fn gear_ratio(&self, axis: usize) -> f64 {
        self.gear.get(axis).copied().unwrap_or(1.0)
    }

    /// Joint-side LuGre friction at the current state, `N F(N q', z)` (positive when it
    /// opposes positive motion).
    fn friction_torque_nm(&self, axis: usize) -> f64 {
        match self.friction.get(axis) {
            Some(Some(f)) => self.gear[axis] * f.friction_nm(self.gear[axis] * self.qd_rad_s[axis]),
            _ => 0.0,
        }
    }

    fn disturbance_torque_nm(&self, axis: usize) -> f64 {
        self.disturbance
            .get(axis)
            .map_or(0.0, |d| d.torque_nm(self.time_s))
    }
}
