//! The force law of one vertex-edge contact element and its analytic derivatives.
//!
//! Geometry (Agapov, Pogorelov & Bidulya; point-plane contact of Pogorelov et al. 2001): the
//! vertex `p` of the *vertex body* V penetrates edge `(a, a + L t)` of the *edge body* E, whose
//! outward unit normal is `n` (`t` is the edge direction, `n = (t.y, -t.x)`). With `r_V = p - x_V`,
//! `r_E = p - x_E` the lever arms and `v_rel` the velocity of the vertex relative to the material
//! point of E under it,
//!
//! ```text
//! delta    = n . (a - p)                          penetration, m
//! v_rel    = v_V + w_V perp(r_V) - v_E - w_E perp(r_E)
//! delta'   = -n . v_rel                           penetration rate
//! v_t      =  t . v_rel                           sliding velocity
//! D        = min(c_n delta', kappa k_n delta)     dashpot, capped at kappa times the spring
//! F_n      = max(0, k_n delta + D)                linear visco-elastic, never pulling
//! xi*      = xi_n + h v_t                         trial tangential spring (backward Euler)
//! F_t*     = -k_t xi* - c_t v_t                   sticking
//! F_t      = F_t*                 if |F_t*| <= mu F_n   (sticking)
//!          = -mu F_n sign(F_t*)   otherwise, with xi = mu F_n sign(xi*) / k_t (sliding)
//! F        = F_n n + F_t t        on V at p; -F on E at p; torques r x F.
//! ```
//!
//! The cap: the plain dashpot `c_n delta'` jumps by `c_n delta'` when a vertex arrives with
//! `delta' > 0`, and a force with a jump has no root for a vertex that needs an equilibrium
//! force inside the jump (Newton then oscillates across it). Capping the dashpot at `kappa`
//! ([`crate::material::DASHPOT_CAP`], 1) times the spring force makes `F_n` continuous in
//! `delta` and `delta'`, zero at first touch, with a slope of at most `(1 + kappa) k_n`: the
//! dashpot is bounded by the spring from above as the no-tension rule bounds it from below
//! (`-k_n delta <= D <= kappa k_n delta`). Damping that vanishes with `delta` is the idea of
//! Hunt & Crossley (1975). Unlike a ramp over a fixed depth, the cap has no length in it, so an
//! impact's restitution is a function of `zeta` and `kappa` alone, the same at every impact
//! speed, and [`crate::material::damping_ratio_for_restitution`] fits the dashpot to the
//! restitution a scene asks for exactly. (A ramp over `1e-3 d` was tried first: it kept the
//! linear law's restitution only while impacts penetrate much deeper than the ramp, and its
//! slope `c_n delta' / delta_r`, tens of `k_n`, made Newton cycle across it on a settling bed.)
//! Before first touch (`delta <= 0`, an element of the outward margin) the element exerts
//! nothing and its tangential spring stays at zero.
//!
//! The tangential spring is a scalar along `t`: in 2D the contact frame has one tangent, so
//! "rotating the stored displacement with the frame" is automatic. Resetting `xi` to the cap in
//! sliding (Cundall & Strack 1979; Luding 2008) keeps the spring from storing energy friction has
//! already dissipated.
//!
//! Frozen status (the primal-dual active-set idea of Hintermüller, Ito & Kunisch 2002, as
//! Abaqus's "severe discontinuity iterations"): an implicit step may evaluate the law with a
//! [`ContactStatus`] held fixed, so that the Newton iteration sees one smooth branch. A contact
//! frozen *open* exerts nothing; one frozen *closed* follows `F_n = k_n delta + r c_n delta'`
//! without the no-tension clip (with `r = 0` for `delta <= 0`: a linear spring in tension); a
//! frozen *sticking* one takes `F_t*` uncapped, a frozen *sliding* one `s mu F_n` with its
//! direction `s` held. Where the status the law would choose is the frozen one, the frozen and
//! the plain law give the same force, which is what the caller checks after convergence.
//!
//! Stiffness (what the implicit method's Newton matrix uses, [`contact_force_and_stiffness`]):
//! with the generalised directions `G_n = (n, r_V x n, -n, -(r_E x n))` and `G_t` likewise (the
//! generalised force is `G_n F_n + G_t F_t`; `delta' = -G_n . q'`, `v_t = G_t . q'`, and to first
//! order `d delta = -G_n . dq`), the laws above give
//!
//! ```text
//! K = dF/dq + alpha dF/dv = -k_nn G_n G_n^T - G_t (k_tt G_t + k_tn G_n)^T
//! k_nn = k_n + alpha c_n                dashpot below its cap
//!      = (1 + kappa) k_n                dashpot at its cap
//! k_tt = alpha (k_t h + c_t)        sticking (0 sliding or frictionless)
//! k_tn = s mu k_nn                  sliding in direction s (0 sticking)
//! ```
//!
//! in one pass with the force, where six seeded derivative passes were needed before. To it is
//! added the geometric stiffness of the force `F` on V with the law's forces held: `F` turns
//! with the edge body, `dF = perp(F) d theta_E`, and acts on lever arms that move,
//! `d r_V = perp(r_V) d theta_V` and `d r_E = dx_V + perp(r_V) d theta_V - dx_E`; its entries are
//! `F`, `r_V . F` and `r_E . F` ([`ContactStiffness`]). The bottom stones of a bed carry a
//! hundred to a thousand times their weight, and there these terms are a tenth of the rotational
//! entries. What is left out is the angular velocities' part of `d v_rel / dq` and the turning
//! of `n` and `t` against `v_rel` (`dn . v_rel`, `dt . v_rel`): of the order of `omega / alpha`
//! and `|v_rel|` against the terms kept, zero for bodies at rest, where the stiffness is the
//! exact Jacobian (the tests beside this module check both).
//!
//! Exact derivatives ([`contact_force_and_jacobian`], which checks the stiffness): for each
//! generalised coordinate `u` of either body (position or velocity) the derivative of every
//! intermediate above is propagated forward (`d delta`, `d v_rel`, `d n`, ...), which gives
//! exact columns of `dF/dq` and `dF/dv` without finite differences. In the sliding mode the
//! sign is held fixed; the Jacobian of a clipped normal force is zero. These are the
//! derivatives of the branch the current iterate is in: at a mode switch the Jacobian is that
//! of the branch chosen, which Newton tolerates (it only affects convergence speed).

use crate::material::ContactLaw;
use ballast_geom::{Vec2, cross, perp};

/// Position and velocity of a rigid body (3 DOF about its centroid).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyState {
    /// Centroid, m.
    pub position: Vec2,
    /// Rotation angle, rad.
    pub angle: f64,
    /// Centroid velocity, m/s.
    pub velocity: Vec2,
    /// Angular velocity, rad/s.
    pub angular_velocity: f64,
}

/// Where the contact sits on each body, in the body frames (fixed for the element's lifetime).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactGeometry {
    /// The vertex, in the vertex body's frame, m.
    pub vertex_local: Vec2,
    /// Start of the edge, in the edge body's frame, m.
    pub edge_start_local: Vec2,
    /// Unit direction of the edge, in the edge body's frame.
    pub edge_direction_local: Vec2,
}

/// Friction mode of a contact.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrictionMode {
    /// Held by the tangential spring-dashpot.
    #[default]
    Sticking,
    /// At the Coulomb cap.
    Sliding,
}

/// The status of a contact the force law can be held to during a Newton solve (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactStatus {
    /// Whether the contact pushes (`F_n > 0`).
    pub closed: bool,
    /// The friction mode (meaningful when closed).
    pub mode: FrictionMode,
    /// Direction of the sliding force, `+1` or `-1` along `t` (meaningful when sliding).
    pub direction: f64,
}

impl ContactStatus {
    /// The status an evaluated contact is in.
    pub fn of(force: &ContactForce) -> Self {
        let closed = force.normal_force > 0.0;
        Self {
            closed,
            mode: if closed { force.mode } else { FrictionMode::Sliding },
            direction: if closed && force.mode == FrictionMode::Sliding {
                force.tangential_force.signum()
            } else {
                0.0
            },
        }
    }
}

/// The evaluated contact: generalised forces on both bodies and the trial state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Force on the vertex body (the edge body gets its opposite), N.
    pub force: Vec2,
    /// Torque on the vertex body about its centroid, N m.
    pub torque_vertex: f64,
    /// Torque on the edge body about its centroid, N m.
    pub torque_edge: f64,
    /// Normal force `F_n >= 0`, N.
    pub normal_force: f64,
    /// Tangential force `F_t` along the edge direction, N.
    pub tangential_force: f64,
    /// Penetration `delta`, m.
    pub depth: f64,
    /// Sliding velocity `v_t`, m/s.
    pub sliding_velocity: f64,
    /// Tangential spring displacement to commit if this iterate is accepted, m.
    pub spring: f64,
    /// Friction mode of this iterate.
    pub mode: FrictionMode,
}

/// Derivatives of the six generalised forces `(F_V.x, F_V.y, tau_V, F_E.x, F_E.y, tau_E)` with
/// respect to the six coordinates `(x_V, y_V, theta_V, x_E, y_E, theta_E)` (`dq`) and their
/// rates (`dv`): `dq[row][col]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactJacobian {
    /// `d(generalised force) / d(position)`.
    pub dq: [[f64; 6]; 6],
    /// `d(generalised force) / d(velocity)`.
    pub dv: [[f64; 6]; 6],
}

/// Everything one evaluation of an element's force law reads: its law and geometry, its
/// committed tangential spring `xi_n`, the step `h` over which `v_t` accumulates into it, and the
/// states of its two bodies with their unit rotations `(cos theta, sin theta)` (computed once
/// per body per evaluation: a sine and cosine per contact would cost more than the force law).
#[derive(Debug, Clone, Copy)]
pub struct ContactInput<'a> {
    /// The force-law parameters.
    pub law: &'a ContactLaw,
    /// Where the contact sits on its bodies.
    pub geometry: &'a ContactGeometry,
    /// The committed tangential spring displacement `xi_n`, m.
    pub spring: f64,
    /// The step over which the sliding velocity accumulates into the spring, s.
    pub h: f64,
    /// State of the vertex body.
    pub vertex: &'a BodyState,
    /// State of the edge body.
    pub edge: &'a BodyState,
    /// Unit rotations of the vertex and edge bodies.
    pub rotations: (Vec2, Vec2),
    /// A status to hold the law to instead of choosing it (module docs); `None`: the law.
    pub frozen: Option<ContactStatus>,
}

impl<'a> ContactInput<'a> {
    /// The input with the rotations computed from the states' angles.
    pub fn new(
        law: &'a ContactLaw,
        geometry: &'a ContactGeometry,
        spring: f64,
        h: f64,
        vertex: &'a BodyState,
        edge: &'a BodyState,
    ) -> Self {
        Self {
            law,
            geometry,
            spring,
            h,
            vertex,
            edge,
            rotations: (Vec2::from_angle(vertex.angle), Vec2::from_angle(edge.angle)),
            frozen: None,
        }
    }

    /// The same input held to `status` (module docs).
    pub fn frozen(self, status: ContactStatus) -> Self {
        Self {
            frozen: Some(status),
            ..self
        }
    }
}

/// World-frame quantities shared by the force and its derivatives.
struct Kinematics {
    p: Vec2,
    r_v: Vec2,
    r_e: Vec2,
    a: Vec2,
    r_a: Vec2,
    n: Vec2,
    t: Vec2,
    v_rel: Vec2,
}

fn kinematics(input: &ContactInput<'_>) -> Kinematics {
    let ContactInput {
        geometry,
        vertex,
        edge,
        rotations: (rot_v, rot_e),
        ..
    } = *input;
    let r_v = rot_v.rotate(geometry.vertex_local);
    let p = vertex.position + r_v;
    let r_a = rot_e.rotate(geometry.edge_start_local);
    let a = edge.position + r_a;
    let t = rot_e.rotate(geometry.edge_direction_local);
    let n = Vec2::new(t.y, -t.x);
    let r_e = p - edge.position;
    let v_rel = vertex.velocity + vertex.angular_velocity * perp(r_v)
        - edge.velocity
        - edge.angular_velocity * perp(r_e);
    Kinematics {
        p,
        r_v,
        r_e,
        a,
        r_a,
        n,
        t,
        v_rel,
    }
}

/// Evaluates the contact force.
#[inline]
pub fn contact_force(input: &ContactInput<'_>) -> ContactForce {
    force_from_kinematics(input.law, &kinematics(input), input.spring, input.h, input.frozen)
}

fn force_from_kinematics(
    law: &ContactLaw,
    k: &Kinematics,
    spring: f64,
    h: f64,
    frozen: Option<ContactStatus>,
) -> ContactForce {
    let depth = k.n.dot(k.a - k.p);
    let depth_rate = -k.n.dot(k.v_rel);
    let sliding_velocity = k.t.dot(k.v_rel);
    // No force before the vertex touches (an element of the outward margin waits with zero
    // force and no spring), and never a pull (the no-tension rule of Schwager & Poschel); the
    // dashpot capped at `kappa` times the spring (module docs). A frozen status replaces both
    // choices.
    let open = match frozen {
        Some(status) => !status.closed,
        None => depth <= 0.0,
    };
    if open {
        return ContactForce {
            depth,
            sliding_velocity,
            mode: FrictionMode::Sliding,
            ..ContactForce::default()
        };
    }
    let unclipped = law.normal_stiffness * depth + dashpot(law, depth, depth_rate).force;
    let normal_force = if frozen.is_some() {
        unclipped
    } else {
        unclipped.max(0.0)
    };
    let (tangential_force, new_spring, mode) = if law.friction > 0.0 {
        let trial_spring = spring + h * sliding_velocity;
        let trial = -law.tangential_stiffness * trial_spring - law.tangential_damping * sliding_velocity;
        let cap = law.friction * normal_force;
        let sticking = match frozen {
            Some(status) => status.mode == FrictionMode::Sticking,
            None => trial.abs() <= cap,
        };
        if sticking {
            (trial, trial_spring, FrictionMode::Sticking)
        } else {
            let sign = frozen.map_or(trial.signum(), |status| status.direction);
            // Reset so that spring and dashpot together give the capped force,
            // -k_t xi - c_t v_t = F_t (Luding 2008): the spring keeps only what friction left.
            let reset = if law.tangential_stiffness > 0.0 {
                -(sign * cap + law.tangential_damping * sliding_velocity) / law.tangential_stiffness
            } else {
                0.0
            };
            (sign * cap, reset, FrictionMode::Sliding)
        }
    } else {
        (0.0, 0.0, FrictionMode::Sliding)
    };
    let force = normal_force * k.n + tangential_force * k.t;
    ContactForce {
        force,
        torque_vertex: cross(k.r_v, force),
        torque_edge: -cross(k.r_e, force),
        normal_force,
        tangential_force,
        depth,
        sliding_velocity,
        spring: new_spring,
        mode,
    }
}

/// The normal dashpot's force and its partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dashpot {
    /// The dashpot's part of `F_n`, N.
    force: f64,
    /// Its derivative against the penetration, N/m.
    d_depth: f64,
    /// Its derivative against the penetration rate, N s/m.
    d_rate: f64,
}

/// The capped dashpot `min(c_n delta', kappa k_n delta)` at penetration `depth` (module docs);
/// nothing before touch (`depth <= 0`, only a contact frozen closed gets there).
#[inline]
fn dashpot(law: &ContactLaw, depth: f64, rate: f64) -> Dashpot {
    if depth <= 0.0 {
        return Dashpot {
            force: 0.0,
            d_depth: 0.0,
            d_rate: 0.0,
        };
    }
    let plain = law.normal_damping * rate;
    let cap = law.dashpot_cap * law.normal_stiffness * depth;
    if plain > cap {
        Dashpot {
            force: cap,
            d_depth: law.dashpot_cap * law.normal_stiffness,
            d_rate: 0.0,
        }
    } else {
        Dashpot {
            force: plain,
            d_depth: 0.0,
            d_rate: law.normal_damping,
        }
    }
}

/// Each body's own 3x3 block of `K = dF/dq + alpha dF/dv` for one contact: the rows and columns
/// of the vertex body (`vertex`) and of the edge body (`edge`). This is all the block-diagonal
/// Newton iteration of the Park method needs (its matrix is `alpha^2 M - K`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OwnBlocks {
    /// `K` of the vertex body's generalised force against its own coordinates.
    pub vertex: [[f64; 3]; 3],
    /// `K` of the edge body's generalised force against its own coordinates.
    pub edge: [[f64; 3]; 3],
}

/// One contact's part of the Newton matrix, `K = dF/dq + alpha dF/dv` over the six coordinates
/// `(x_V, y_V, theta_V, x_E, y_E, theta_E)`, in the form the force law gives it (module docs,
/// "Stiffness"):
///
/// ```text
/// K = -k_nn G_n G_n^T - G_t (k_tt G_t + k_tn G_n)^T + K_geo(F, r_V . F, r_E . F)
/// ```
///
/// `G_n` and `G_t` are the generalised directions of the normal and the tangent (the
/// generalised force is `G_n F_n + G_t F_t`, and `delta' = -G_n . q'`, `v_t = G_t . q'`);
/// `K_geo` is the geometric stiffness of the force `F` on V turning with the edge body and
/// acting on moving lever arms. A few vectors and numbers instead of two 6x6 matrices: the
/// per-body blocks are a few products, and a product `K x` costs two dot products and the
/// geometric terms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactStiffness {
    /// `G_n = (n, r_V x n, -n, -(r_E x n))`.
    pub normal: [f64; 6],
    /// `G_t = (t, r_V x t, -t, -(r_E x t))`.
    pub tangent: [f64; 6],
    /// `k_nn = k_n + alpha c_n`, or `(1 + kappa) k_n` with the dashpot at its cap, N/m: the
    /// normal force's stiffness against penetration, with its dashpot at the implicit
    /// formula's `alpha`.
    pub normal_stiffness: f64,
    /// `k_tt = alpha (k_t h + c_t)` when sticking (0 otherwise), N/m.
    pub tangential_stiffness: f64,
    /// `k_tn = s mu k_nn` when sliding in direction `s` (0 otherwise), N/m.
    pub slip_coupling: f64,
    /// The force `F` on the vertex body, N.
    pub force: [f64; 2],
    /// `r_V . F`, N m.
    pub vertex_arm_force: f64,
    /// `r_E . F`, N m.
    pub edge_arm_force: f64,
}

impl ContactStiffness {
    /// `K x` for the six coordinates `x` of the contact's two bodies.
    #[inline]
    pub fn apply(&self, x: &[f64; 6]) -> [f64; 6] {
        let along_normal: f64 = self.normal.iter().zip(x).map(|(g, x)| g * x).sum();
        let along_tangent: f64 = self.tangent.iter().zip(x).map(|(g, x)| g * x).sum();
        let normal = -self.normal_stiffness * along_normal;
        let tangent = -(self.tangential_stiffness * along_tangent + self.slip_coupling * along_normal);
        let mut y: [f64; 6] = std::array::from_fn(|i| normal * self.normal[i] + tangent * self.tangent[i]);
        // The geometric terms (the `geometric` entries below), written out.
        let [fx, fy] = self.force;
        let (a_v, a_e) = (self.vertex_arm_force, self.edge_arm_force);
        y[0] -= fy * x[5];
        y[1] += fx * x[5];
        y[2] += a_v * (x[5] - x[2]);
        y[3] += fy * x[5];
        y[4] -= fx * x[5];
        y[5] += fy * (x[3] - x[0]) + fx * (x[1] - x[4]) + a_v * x[2] - a_e * x[5];
        y
    }

    /// Entry `[row][col]` of the geometric stiffness: with the law's forces held, the force on
    /// V turns with the edge body (`dF = perp(F) d theta_E`) and acts on lever arms that move
    /// (`d r_V = perp(r_V) d theta_V`, `d r_E = dx_V + perp(r_V) d theta_V - dx_E`).
    #[inline]
    fn geometric(&self, row: usize, col: usize) -> f64 {
        let [fx, fy] = self.force;
        let (a_v, a_e) = (self.vertex_arm_force, self.edge_arm_force);
        match (row, col) {
            (0, 5) | (5, 0) => -fy,
            (1, 5) | (5, 1) => fx,
            (2, 2) => -a_v,
            (2, 5) | (5, 2) => a_v,
            (3, 5) | (5, 3) => fy,
            (4, 5) | (5, 4) => -fx,
            (5, 5) => -a_e,
            _ => 0.0,
        }
    }

    /// Entry `K[row][col]`.
    #[inline]
    fn entry(&self, row: usize, col: usize) -> f64 {
        let (n, t) = (&self.normal, &self.tangent);
        self.geometric(row, col)
            - (self.normal_stiffness * n[row] * n[col]
                + t[row] * (self.tangential_stiffness * t[col] + self.slip_coupling * n[col]))
    }

    /// The whole 6x6 `K`.
    pub fn matrix(&self) -> [[f64; 6]; 6] {
        std::array::from_fn(|r| std::array::from_fn(|c| self.entry(r, c)))
    }

    /// The own 3x3 block of `K` of the body on `side` of the contact.
    #[inline]
    pub fn own_block(&self, side: crate::Side) -> [[f64; 3]; 3] {
        // One branch per side, so that every entry's indices are constants (`geometric` folds).
        match side {
            crate::Side::Vertex => std::array::from_fn(|r| std::array::from_fn(|c| self.entry(r, c))),
            crate::Side::Edge => std::array::from_fn(|r| std::array::from_fn(|c| self.entry(3 + r, 3 + c))),
        }
    }

    /// Each body's own 3x3 block of `K`.
    pub fn own_blocks(&self) -> OwnBlocks {
        OwnBlocks {
            vertex: self.own_block(crate::Side::Vertex),
            edge: self.own_block(crate::Side::Edge),
        }
    }
}

/// The force and the contact's stiffness in the Newton matrix at `alpha` (module docs,
/// "Stiffness"): the derivatives of the normal and tangential force laws along the contact's
/// generalised directions, in one pass with the force. A clipped contact (open, or a normal
/// force clipped at zero) has none.
pub fn contact_force_and_stiffness(input: &ContactInput<'_>, alpha: f64) -> (ContactForce, ContactStiffness) {
    let law = input.law;
    let k = kinematics(input);
    let f = force_from_kinematics(law, &k, input.spring, input.h, input.frozen);
    let clipped = match input.frozen {
        Some(status) => !status.closed,
        None => f.normal_force <= 0.0,
    };
    if clipped {
        return (f, ContactStiffness::default());
    }
    let generalised = |w: Vec2| [w.x, w.y, cross(k.r_v, w), -w.x, -w.y, -cross(k.r_e, w)];
    let depth_rate = -k.n.dot(k.v_rel);
    let dashpot = dashpot(law, f.depth, depth_rate);
    let normal_stiffness = law.normal_stiffness + dashpot.d_depth + alpha * dashpot.d_rate;
    let (tangential_stiffness, slip_coupling) = match f.mode {
        _ if law.friction <= 0.0 => (0.0, 0.0),
        FrictionMode::Sticking => (
            alpha * (law.tangential_stiffness * input.h + law.tangential_damping),
            0.0,
        ),
        FrictionMode::Sliding => (
            0.0,
            sliding_direction(input, &f) * law.friction * normal_stiffness,
        ),
    };
    let stiffness = ContactStiffness {
        normal: generalised(k.n),
        tangent: generalised(k.t),
        normal_stiffness,
        tangential_stiffness,
        slip_coupling,
        force: [f.force.x, f.force.y],
        vertex_arm_force: k.r_v.dot(f.force),
        edge_arm_force: k.r_e.dot(f.force),
    };
    (f, stiffness)
}

/// Derivatives of the intermediate quantities along one coordinate.
#[derive(Default, Clone, Copy)]
struct Seed {
    dp: Vec2,
    dr_v: Vec2,
    dr_e: Vec2,
    da: Vec2,
    rotates_edge: bool,
    dv_rel: Vec2,
}

/// What the derivatives of one contact start from: its kinematics, the position seeds of the six
/// coordinates and the velocity seeds of their rates.
type DerivativeStart = (Kinematics, [Seed; 6], [Vec2; 6]);

/// The force, and unless the contact is clipped (a separating contact exerts nothing,
/// whatever the coordinates nearby, so its derivatives are zero) the kinematics and the seeds
/// its derivatives start from.
fn force_and_seeds(input: &ContactInput<'_>) -> (ContactForce, Option<DerivativeStart>) {
    let k = kinematics(input);
    let f = force_from_kinematics(input.law, &k, input.spring, input.h, input.frozen);
    let clipped = match input.frozen {
        Some(status) => !status.closed,
        None => f.normal_force <= 0.0,
    };
    if clipped {
        return (f, None);
    }
    let (position_seeds, velocity_seeds) = seeds(&k, input.vertex, input.edge);
    (f, Some((k, position_seeds, velocity_seeds)))
}

/// Direction of the sliding force: the frozen status's, or the law's own.
fn sliding_direction(input: &ContactInput<'_>, f: &ContactForce) -> f64 {
    input
        .frozen
        .map_or(f.tangential_force.signum(), |status| status.direction)
}

/// Evaluates the force and its full Jacobian (all 6x6 of `dF/dq` and `dF/dv`).
pub fn contact_force_and_jacobian(input: &ContactInput<'_>) -> (ContactForce, ContactJacobian) {
    let (law, h) = (input.law, input.h);
    let mut jac = ContactJacobian::default();
    let (f, derivatives) = force_and_seeds(input);
    let Some((k, position_seeds, velocity_seeds)) = derivatives else {
        return (f, jac);
    };
    let slide = sliding_direction(input, &f);
    for col in 0..6 {
        let position = position_seeds[col];
        let d_pos = directional(law, &k, &f, h, slide, &position);
        let velocity = Seed {
            dv_rel: velocity_seeds[col],
            ..Default::default()
        };
        let d_vel = directional(law, &k, &f, h, slide, &velocity);
        for row in 0..6 {
            jac.dq[row][col] = d_pos[row];
            jac.dv[row][col] = d_vel[row];
        }
    }
    (f, jac)
}

/// The seeds of the six coordinates `(x_V, y_V, theta_V, x_E, y_E, theta_E)`: how each
/// intermediate moves with a unit change of the coordinate (position seeds) and how `v_rel`
/// moves with a unit change of its rate (velocity seeds: only `v_rel` depends on velocities).
fn seeds(k: &Kinematics, vertex: &BodyState, edge: &BodyState) -> ([Seed; 6], [Vec2; 6]) {
    let (w_v, w_e) = (vertex.angular_velocity, edge.angular_velocity);
    let ex = Vec2::X;
    let ey = Vec2::Y;
    // Position seeds (x_V, y_V, theta_V, x_E, y_E, theta_E).
    let position_seeds = [
        Seed {
            dp: ex,
            dr_e: ex,
            dv_rel: -w_e * perp(ex),
            ..Default::default()
        },
        Seed {
            dp: ey,
            dr_e: ey,
            dv_rel: -w_e * perp(ey),
            ..Default::default()
        },
        Seed {
            dp: perp(k.r_v),
            dr_v: perp(k.r_v),
            dr_e: perp(k.r_v),
            dv_rel: -(w_v - w_e) * k.r_v,
            ..Default::default()
        },
        Seed {
            da: ex,
            dr_e: -ex,
            dv_rel: w_e * perp(ex),
            ..Default::default()
        },
        Seed {
            da: ey,
            dr_e: -ey,
            dv_rel: w_e * perp(ey),
            ..Default::default()
        },
        Seed {
            da: perp(k.r_a),
            rotates_edge: true,
            ..Default::default()
        },
    ];
    // Velocity seeds (v_V.x, v_V.y, w_V, v_E.x, v_E.y, w_E): only v_rel moves.
    let velocity_seeds = [ex, ey, perp(k.r_v), -ex, -ey, -perp(k.r_e)];
    (position_seeds, velocity_seeds)
}

/// Forward derivative of the six generalised forces along one seed.
/// `slide` is the direction of the sliding force (the law's, or the frozen status's).
fn directional(law: &ContactLaw, k: &Kinematics, f: &ContactForce, h: f64, slide: f64, s: &Seed) -> [f64; 6] {
    let (dn, dt) = if s.rotates_edge {
        (perp(k.n), perp(k.t))
    } else {
        (Vec2::ZERO, Vec2::ZERO)
    };
    let d_depth = dn.dot(k.a - k.p) + k.n.dot(s.da - s.dp);
    let d_rate = -(dn.dot(k.v_rel) + k.n.dot(s.dv_rel));
    let d_vt = dt.dot(k.v_rel) + k.t.dot(s.dv_rel);
    let depth_rate = -k.n.dot(k.v_rel);
    let dashpot = dashpot(law, f.depth, depth_rate);
    let d_fn = (law.normal_stiffness + dashpot.d_depth) * d_depth + dashpot.d_rate * d_rate;
    let d_ft = match f.mode {
        _ if law.friction <= 0.0 => 0.0,
        FrictionMode::Sticking => -(law.tangential_stiffness * h + law.tangential_damping) * d_vt,
        FrictionMode::Sliding => slide * law.friction * d_fn,
    };
    let d_force = d_fn * k.n + f.normal_force * dn + d_ft * k.t + f.tangential_force * dt;
    let d_tau_v = cross(s.dr_v, f.force) + cross(k.r_v, d_force);
    let d_tau_e = -(cross(s.dr_e, f.force) + cross(k.r_e, d_force));
    [d_force.x, d_force.y, d_tau_v, -d_force.x, -d_force.y, d_tau_e]
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn law(friction: f64) -> ContactLaw {
        ContactLaw {
            normal_stiffness: 2.0e5,
            normal_damping: 150.0,
            tangential_stiffness: 8.0e4,
            tangential_damping: 20.0,
            friction,
            dashpot_cap: f64::INFINITY,
        }
    }

    fn geometry() -> ContactGeometry {
        ContactGeometry {
            vertex_local: Vec2::new(0.013, -0.021),
            edge_start_local: Vec2::new(-0.02, 0.015),
            edge_direction_local: Vec2::new(0.8, -0.6),
        }
    }

    /// States in which the vertex is inside the edge body by about 1 mm, moving.
    fn states() -> (BodyState, BodyState) {
        let edge = BodyState {
            position: Vec2::new(0.0, 0.0),
            angle: 0.3,
            velocity: Vec2::new(0.02, -0.01),
            angular_velocity: 0.7,
        };
        let g = geometry();
        let rot = Vec2::from_angle(edge.angle);
        let a = edge.position + rot.rotate(g.edge_start_local);
        let t = rot.rotate(g.edge_direction_local);
        let n = Vec2::new(t.y, -t.x);
        let target = a + 0.01 * t - 0.001 * n; // 1 mm inside
        let angle_v = -0.4;
        let position_v = target - Vec2::from_angle(angle_v).rotate(g.vertex_local);
        let vertex = BodyState {
            position: position_v,
            angle: angle_v,
            velocity: Vec2::new(-0.05, 0.03),
            angular_velocity: -1.1,
        };
        (vertex, edge)
    }

    fn generalised(f: &ContactForce) -> [f64; 6] {
        [
            f.force.x,
            f.force.y,
            f.torque_vertex,
            -f.force.x,
            -f.force.y,
            f.torque_edge,
        ]
    }

    fn perturbed(
        vertex: &BodyState,
        edge: &BodyState,
        col: usize,
        eps: f64,
        velocity: bool,
    ) -> (BodyState, BodyState) {
        let (mut v, mut e) = (*vertex, *edge);
        let body = if col < 3 { &mut v } else { &mut e };
        match (col % 3, velocity) {
            (0, false) => body.position.x += eps,
            (1, false) => body.position.y += eps,
            (2, false) => body.angle += eps,
            (0, true) => body.velocity.x += eps,
            (1, true) => body.velocity.y += eps,
            _ => body.angular_velocity += eps,
        }
        (v, e)
    }

    fn check_against_finite_differences(friction: f64, spring: f64, expect: FrictionMode) {
        check_law_against_finite_differences(law(friction), spring, expect);
    }

    fn check_law_against_finite_differences(law: ContactLaw, spring: f64, expect: FrictionMode) {
        let (vertex, edge) = states();
        check_at_states(law, spring, expect, None, vertex, edge);
    }

    /// The analytic Jacobian against central differences at the given states, with the law
    /// held to `held` when given.
    fn check_at_states(
        law: ContactLaw,
        spring: f64,
        expect: FrictionMode,
        held: Option<ContactStatus>,
        vertex: BodyState,
        edge: BodyState,
    ) {
        let (g, h) = (geometry(), 1e-4);
        fn with(input: ContactInput<'_>, frozen: Option<ContactStatus>) -> ContactInput<'_> {
            ContactInput { frozen, ..input }
        }
        let (f, jac) = contact_force_and_jacobian(&with(
            ContactInput::new(&law, &g, spring, h, &vertex, &edge),
            held,
        ));
        assert_eq!(f.mode, expect);
        if held.is_none() {
            assert!(f.normal_force > 0.0);
        }
        for velocity in [false, true] {
            for col in 0..6 {
                let eps = if velocity { 1e-6 } else { 1e-8 };
                let (vp, ep) = perturbed(&vertex, &edge, col, eps, velocity);
                let (vm, em) = perturbed(&vertex, &edge, col, -eps, velocity);
                let fp = generalised(&contact_force(&with(
                    ContactInput::new(&law, &g, spring, h, &vp, &ep),
                    held,
                )));
                let fm = generalised(&contact_force(&with(
                    ContactInput::new(&law, &g, spring, h, &vm, &em),
                    held,
                )));
                for row in 0..6 {
                    let fd = (fp[row] - fm[row]) / (2.0 * eps);
                    let an = if velocity {
                        jac.dv[row][col]
                    } else {
                        jac.dq[row][col]
                    };
                    let scale = fd.abs().max(an.abs()).max(1e-3 * law.normal_stiffness * 1e-2);
                    assert!(
                        (fd - an).abs() / scale < 1e-6,
                        "row {row} col {col} velocity {velocity}: fd {fd} analytic {an}"
                    );
                }
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences_frictionless() {
        check_against_finite_differences(0.0, 0.0, FrictionMode::Sliding);
    }

    #[test]
    fn jacobian_matches_finite_differences_sticking() {
        check_against_finite_differences(0.8, 1e-4, FrictionMode::Sticking);
    }

    #[test]
    fn jacobian_matches_finite_differences_sliding() {
        check_against_finite_differences(0.3, 5e-3, FrictionMode::Sliding);
    }

    #[test]
    fn jacobian_matches_finite_differences_with_the_dashpot_at_its_cap() {
        let (vertex, edge) = states();
        let (plain, g) = (law(0.8), geometry());
        let f = contact_force(&ContactInput::new(&plain, &g, 0.0, 1e-4, &vertex, &edge));
        let rate = -kinematics(&ContactInput::new(&plain, &g, 0.0, 1e-4, &vertex, &edge))
            .n
            .dot(kinematics(&ContactInput::new(&plain, &g, 0.0, 1e-4, &vertex, &edge)).v_rel);
        assert!(rate > 0.0, "the states approach: delta' = {rate}");
        // A cap at half the dashpot's force binds at these states.
        let cap = 0.5 * plain.normal_damping * rate / (plain.normal_stiffness * f.depth);
        for (friction, spring, mode) in [
            (0.0, 0.0, FrictionMode::Sliding),
            (0.8, 1e-4, FrictionMode::Sticking),
        ] {
            let capped = ContactLaw {
                dashpot_cap: cap,
                ..law(friction)
            };
            let f = contact_force(&ContactInput::new(&capped, &g, spring, 1e-4, &vertex, &edge));
            assert_relative_eq!(
                f.normal_force,
                (1.0 + cap) * capped.normal_stiffness * f.depth,
                max_relative = 1e-12
            );
            check_law_against_finite_differences(capped, spring, mode);
        }
    }

    #[test]
    fn a_frictionless_contact_keeps_no_tangential_spring() {
        // Sliding with a tangential dashpot and a spring left from before: without friction
        // the tangential force is zero and the spring is dropped, not reset to balance the
        // dashpot as a capped sliding contact's is.
        let (vertex, edge) = states();
        let (law, g) = (law(0.0), geometry());
        let f = contact_force(&ContactInput::new(&law, &g, 1e-4, 1e-4, &vertex, &edge));
        assert!(f.normal_force > 0.0 && f.sliding_velocity != 0.0, "{f:?}");
        assert_eq!(f.tangential_force, 0.0);
        assert_eq!(f.spring.to_bits(), 0.0f64.to_bits(), "{f:?}");
        assert_eq!(f.mode, FrictionMode::Sliding);
    }

    #[test]
    fn a_sliding_contact_without_tangential_stiffness_keeps_no_spring() {
        // Only a dashpot (k_t = 0) above the Coulomb cap: there is no spring to reset, so it
        // stays zero instead of the reset's division by k_t.
        let (vertex, edge) = states();
        let law = ContactLaw {
            tangential_stiffness: 0.0,
            tangential_damping: 1e5,
            ..law(0.3)
        };
        let f = contact_force(&ContactInput::new(&law, &geometry(), 0.0, 1e-4, &vertex, &edge));
        assert_eq!(f.mode, FrictionMode::Sliding, "{f:?}");
        assert_eq!(f.spring.to_bits(), 0.0f64.to_bits(), "{f:?}");
        assert_eq!(f.tangential_force.abs(), 0.3 * f.normal_force);
    }

    /// A vertex arriving at 1 m/s: the normal force as it crosses `delta = 0`.
    fn normal_force_at_depth(law: &ContactLaw, depth: f64) -> f64 {
        let geometry = ContactGeometry {
            vertex_local: Vec2::ZERO,
            edge_start_local: Vec2::new(-1.0, 0.0),
            edge_direction_local: Vec2::X,
        };
        // Edge along +x with outward normal (0, -1): the edge body lies above y = 0 and a
        // vertex at y = depth is `depth` inside it, approaching upward.
        let edge = BodyState::default();
        let vertex = BodyState {
            position: Vec2::new(0.0, depth),
            velocity: Vec2::new(0.0, 1.0),
            ..Default::default()
        };
        contact_force(&ContactInput::new(law, &geometry, 0.0, 1e-4, &vertex, &edge)).normal_force
    }

    #[test]
    fn normal_force_is_continuous_at_first_touch() {
        let capped = ContactLaw {
            dashpot_cap: crate::material::DASHPOT_CAP,
            ..law(0.5)
        };
        assert_eq!(normal_force_at_depth(&capped, -1e-9), 0.0);
        // Just inside, the force is (1 + kappa) k_n delta and tends to zero with the depth: no
        // jump of c_n delta' = 150 N.
        for depth in [1e-5, 1e-9, 1e-12] {
            let f = normal_force_at_depth(&capped, depth);
            let spring = capped.normal_stiffness * depth;
            assert_relative_eq!(f, (1.0 + capped.dashpot_cap) * spring, max_relative = 1e-9);
        }
        // Once the spring carries more than c_n delta' / kappa, the law is the linear one.
        let depth = 2.0 * capped.normal_damping / (capped.dashpot_cap * capped.normal_stiffness);
        let f = normal_force_at_depth(&capped, depth);
        assert_relative_eq!(
            f,
            capped.normal_stiffness * depth + capped.normal_damping,
            max_relative = 1e-12
        );
        // Without a cap the dashpot jumps in at once (the old law).
        let plain = law(0.5);
        assert!(normal_force_at_depth(&plain, 1e-12) > 0.99 * plain.normal_damping);
    }

    #[test]
    fn an_element_before_first_touch_exerts_nothing_and_keeps_no_spring() {
        let (geometry, vertex, edge) = {
            let geometry = ContactGeometry {
                vertex_local: Vec2::ZERO,
                edge_start_local: Vec2::new(-1.0, 0.0),
                edge_direction_local: Vec2::X,
            };
            let vertex = BodyState {
                position: Vec2::new(0.0, -1e-4),
                velocity: Vec2::new(0.3, 1.0),
                ..Default::default()
            };
            (geometry, vertex, BodyState::default())
        };
        let law = law(0.5);
        let f = contact_force(&ContactInput::new(&law, &geometry, 2e-5, 1e-4, &vertex, &edge));
        assert!(f.depth < 0.0);
        assert_eq!((f.normal_force, f.tangential_force, f.spring), (0.0, 0.0, 0.0));
        assert_eq!(f.force, Vec2::ZERO);
    }

    /// `K = dF/dq + alpha dF/dv` of the exact derivatives.
    fn exact_k(input: &ContactInput<'_>, alpha: f64) -> [[f64; 6]; 6] {
        let (_, all) = contact_force_and_jacobian(input);
        std::array::from_fn(|r| std::array::from_fn(|c| all.dq[r][c] + alpha * all.dv[r][c]))
    }

    /// Largest entry of `a - b` against the largest entry of `b`.
    fn relative_difference(a: &[[f64; 6]; 6], b: &[[f64; 6]; 6]) -> f64 {
        let largest = b.iter().flatten().fold(0.0_f64, |m, x| m.max(x.abs()));
        let difference = a
            .iter()
            .flatten()
            .zip(b.iter().flatten())
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
        difference / largest
    }

    /// [`states_at_depth`], moving as in [`states`] or at rest.
    fn states_inside(depth: f64, moving: bool) -> (BodyState, BodyState) {
        let (mut vertex, mut edge) = states_at_depth(depth);
        if !moving {
            for s in [&mut vertex, &mut edge] {
                s.velocity = Vec2::ZERO;
                s.angular_velocity = 0.0;
            }
        }
        (vertex, edge)
    }

    #[test]
    fn at_rest_the_stiffness_is_the_exact_jacobian() {
        // What the stiffness leaves out moves with the velocities: for bodies at rest it is the
        // whole Jacobian, in each friction mode, at 1 mm inside (200 N on lever arms of about
        // 25 mm, where the geometric terms count) and barely touching.
        let alpha = 1.7e4;
        for depth in [1e-3, 1e-8] {
            for (friction, spring, mode) in [
                (0.0, 0.0, FrictionMode::Sliding),
                (0.8, 1e-12, FrictionMode::Sticking),
                (0.3, 5e-3, FrictionMode::Sliding),
            ] {
                let (vertex, edge) = states_inside(depth, false);
                let (law, g) = (law(friction), geometry());
                let input = ContactInput::new(&law, &g, spring, 1e-4, &vertex, &edge);
                let (f, stiffness) = contact_force_and_stiffness(&input, alpha);
                assert_eq!(f, contact_force(&input));
                assert!(
                    f.normal_force > 0.0 && (friction == 0.0 || f.mode == mode),
                    "{f:?}"
                );
                let difference = relative_difference(&stiffness.matrix(), &exact_k(&input, alpha));
                assert!(
                    difference < 1e-12,
                    "depth {depth}, friction {friction}: {difference}"
                );
            }
        }
    }

    #[test]
    fn moving_the_stiffness_leaves_out_only_small_velocity_terms() {
        // Moving at 0.05 m/s and about 1 rad/s: the terms left out are present and of the
        // order of omega / alpha = 6e-5 of the largest entry.
        let (vertex, edge) = states_inside(1e-3, true);
        let (law, g, alpha) = (law(0.8), geometry(), 1.7e4);
        let input = ContactInput::new(&law, &g, 0.0, 1e-4, &vertex, &edge);
        let (_, stiffness) = contact_force_and_stiffness(&input, alpha);
        let difference = relative_difference(&stiffness.matrix(), &exact_k(&input, alpha));
        assert!(difference > 1e-6 && difference < 1e-4, "{difference}");
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn the_stiffness_product_and_blocks_agree_with_its_matrix() {
        let (vertex, edge) = states();
        for friction in [0.0, 0.8, 0.3] {
            let (law, g) = (law(friction), geometry());
            let spring = if friction == 0.3 { 5e-3 } else { 0.0 };
            let input = ContactInput::new(&law, &g, spring, 1e-4, &vertex, &edge);
            let (_, stiffness) = contact_force_and_stiffness(&input, 1.7e4);
            let k = stiffness.matrix();
            let x = [0.3, -1.2, 0.7, 2.0, -0.4, 1.1];
            let product = stiffness.apply(&x);
            for r in 0..6 {
                let expected: f64 = (0..6).map(|c| k[r][c] * x[c]).sum();
                assert_relative_eq!(product[r], expected, max_relative = 1e-12, epsilon = 1e-9);
            }
            let own = stiffness.own_blocks();
            for r in 0..3 {
                for c in 0..3 {
                    assert_eq!(own.vertex[r][c], k[r][c]);
                    assert_eq!(own.edge[r][c], k[3 + r][3 + c]);
                }
            }
        }
    }

    #[test]
    fn an_open_or_clipped_contact_has_no_stiffness() {
        let (vertex, edge) = states_inside(-1e-4, true);
        let (law, g) = (law(0.5), geometry());
        let input = ContactInput::new(&law, &g, 0.0, 1e-4, &vertex, &edge);
        assert_eq!(
            contact_force_and_stiffness(&input, 1e4).1,
            ContactStiffness::default()
        );
        let open = ContactStatus {
            closed: false,
            ..ContactStatus::default()
        };
        let (vertex, edge) = states();
        let input = ContactInput::new(&law, &g, 0.0, 1e-4, &vertex, &edge).frozen(open);
        assert_eq!(
            contact_force_and_stiffness(&input, 1e4).1,
            ContactStiffness::default()
        );
    }

    #[test]
    fn force_never_pulls_and_newtons_third_law_holds() {
        let (mut vertex, edge) = states();
        let g = geometry();
        let f = contact_force(&ContactInput::new(&law(0.5), &g, 0.0, 1e-4, &vertex, &edge));
        assert_relative_eq!(f.depth, 0.001, epsilon = 1e-12);
        // Total torque about the origin vanishes: both forces act at the same point.
        let tau_total = f.torque_vertex
            + f.torque_edge
            + cross(vertex.position, f.force)
            + cross(edge.position, -f.force);
        assert!(tau_total.abs() < 1e-12, "{tau_total}");
        // Pulling apart fast: the damping term would pull, the force clips at zero.
        let t = Vec2::from_angle(edge.angle).rotate(g.edge_direction_local);
        vertex.velocity = 10.0 * Vec2::new(t.y, -t.x);
        let f = contact_force(&ContactInput::new(&law(0.5), &g, 0.0, 1e-4, &vertex, &edge));
        assert_eq!(f.normal_force, 0.0);
        assert_eq!(f.tangential_force, 0.0);
    }

    #[test]
    fn sliding_caps_friction_and_resets_the_spring() {
        let (vertex, edge) = states();
        let law = law(0.3);
        let f = contact_force(&ContactInput::new(&law, &geometry(), 5e-3, 1e-4, &vertex, &edge));
        assert_eq!(f.mode, FrictionMode::Sliding);
        assert_relative_eq!(f.tangential_force.abs(), 0.3 * f.normal_force, epsilon = 1e-12);
        let reproduced = -law.tangential_stiffness * f.spring - law.tangential_damping * f.sliding_velocity;
        assert_relative_eq!(reproduced, f.tangential_force, epsilon = 1e-9);
    }

    /// The vertex of [`states`] moved out of the edge body to `depth` (negative: outside).
    fn states_at_depth(depth: f64) -> (BodyState, BodyState) {
        let (mut vertex, edge) = states();
        let k = kinematics(&ContactInput::new(
            &law(0.5),
            &geometry(),
            0.0,
            1e-4,
            &vertex,
            &edge,
        ));
        let now = k.n.dot(k.a - k.p);
        vertex.position += (now - depth) * k.n;
        (vertex, edge)
    }

    #[test]
    fn a_held_status_that_is_the_laws_own_gives_the_laws_force() {
        let (g, h) = (geometry(), 1e-4);
        for (depth, friction, spring) in [
            (1e-3, 0.8, 1e-4),
            (1e-3, 0.3, 5e-3),
            (-1e-4, 0.5, 0.0),
            (1e-3, 0.0, 0.0),
        ] {
            let law = law(friction);
            let (vertex, edge) = states_at_depth(depth);
            let input = ContactInput::new(&law, &g, spring, h, &vertex, &edge);
            let plain = contact_force_and_jacobian(&input);
            let held = contact_force_and_jacobian(&input.frozen(ContactStatus::of(&plain.0)));
            assert_eq!(plain, held, "depth {depth}, friction {friction}, spring {spring}");
        }
    }

    #[test]
    fn a_contact_held_closed_pulls_and_one_held_sticking_passes_the_cap() {
        let (law, g, h) = (law(0.5), geometry(), 1e-4);
        let (vertex, edge) = states_at_depth(-1e-4);
        let closed = ContactStatus {
            closed: true,
            mode: FrictionMode::Sticking,
            direction: 0.0,
        };
        let spring = 1e-2;
        let f = contact_force(&ContactInput::new(&law, &g, spring, h, &vertex, &edge).frozen(closed));
        // A linear spring in tension, no dashpot before touch: F_n = k delta.
        assert_relative_eq!(f.normal_force, law.normal_stiffness * -1e-4, max_relative = 1e-9);
        assert_eq!(f.mode, FrictionMode::Sticking);
        assert!(f.tangential_force.abs() > law.friction * f.normal_force.abs());
        // Held open, a penetrating vertex exerts nothing.
        let (vertex, edge) = states_at_depth(1e-3);
        let open = ContactStatus {
            closed: false,
            ..closed
        };
        let f = contact_force(&ContactInput::new(&law, &g, spring, h, &vertex, &edge).frozen(open));
        assert_eq!((f.normal_force, f.tangential_force), (0.0, 0.0));
    }

    #[test]
    fn jacobian_matches_finite_differences_with_the_status_held() {
        let law = ContactLaw {
            dashpot_cap: 1e-3,
            ..law(0.5)
        };
        // Held closed in tension (sticking past the cap), held closed with a shallow vertex
        // whose dashpot is at its cap, and held sliding against the direction the law would
        // choose.
        let (tension_v, tension_e) = states_at_depth(-1e-4);
        let (shallow_v, shallow_e) = states_at_depth(5e-4);
        let g = geometry();
        let at_cap = contact_force(&ContactInput::new(&law, &g, 0.0, 1e-4, &shallow_v, &shallow_e));
        assert_relative_eq!(
            at_cap.normal_force,
            (1.0 + law.dashpot_cap) * law.normal_stiffness * at_cap.depth,
            max_relative = 1e-9
        );
        let sticking = ContactStatus {
            closed: true,
            mode: FrictionMode::Sticking,
            direction: 0.0,
        };
        check_at_states(
            law,
            1e-2,
            FrictionMode::Sticking,
            Some(sticking),
            tension_v,
            tension_e,
        );
        check_at_states(
            law,
            1e-2,
            FrictionMode::Sticking,
            Some(sticking),
            shallow_v,
            shallow_e,
        );
        let (vertex, edge) = states();
        for direction in [1.0, -1.0] {
            let sliding = ContactStatus {
                closed: true,
                mode: FrictionMode::Sliding,
                direction,
            };
            check_at_states(law, 5e-3, FrictionMode::Sliding, Some(sliding), vertex, edge);
        }
    }
}
