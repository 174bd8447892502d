//! The two transformation systems and their forcing targets.
//!
//! Both share `τ ẋ = v` and the spring–damper `K (g − x) − D v`; they differ in how the learned
//! forcing term `f(s) = s Σᵢ ψᵢ(s) wᵢ / Σⱼ ψⱼ(s)` enters the acceleration:
//!
//! * **Ijspeert** (original, thesis eq. 3.1/3.5): `τ v̇ = K (g − x) − D v + (g − x₀) f(s)`.
//!   The forcing term is scaled by `g − x₀`, so a movement whose start equals its goal cannot be
//!   learned, and a goal close to the start mirrors or shrinks the shape.
//! * **Pastor / Hoffmann** (improved, thesis eq. 3.6/3.7):
//!   `τ v̇ = K (g − x) − D v − K (g − x₀) s + K f(s)`. The forcing term no longer depends on
//!   the goal, so start = goal works, new goals keep the shape, and a batch of goals shares one
//!   forcing term.

/// Which transformation system a DMP uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// Original form, forcing scaled by `g − x₀` (Ijspeert et al. 2002).
    Ijspeert,
    /// Improved form with the forcing independent of the goal (Pastor et al. 2009, Hoffmann et al. 2009).
    Pastor,
}

impl std::str::FromStr for Formulation {
    type Err = crate::Error;

    /// Parses `"pastor"` / `"ijspeert"` (case-insensitive; `"hoffmann"`, `"improved"` and
    /// `"original"` too).
    fn from_str(name: &str) -> crate::Result<Self> {
        match name.to_ascii_lowercase().as_str() {
            "pastor" | "hoffmann" | "improved" => Ok(Self::Pastor),
            "ijspeert" | "original" => Ok(Self::Ijspeert),
            _ => Err(crate::Error::InvalidParameter(format!("formulation must be \"pastor\" or \"ijspeert\", got {name:?}"))),
        }
    }
}

impl Formulation {

    /// The canonical lowercase name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Pastor => "pastor",
            Self::Ijspeert => "ijspeert",
        }
    }

    /// The forcing value that makes the system follow a sample `(y, τẏ, τ²ÿ)` exactly
    /// (thesis eq. 3.5 / 3.7), for stiffness `k`, damping `d`, phase `s`, start `x0`, goal `g`.
    #[inline]
    #[must_use]
    #[allow(clippy::too_many_arguments)]
    pub fn forcing_target(self, k: f64, d: f64, s: f64, x0: f64, g: f64, y: f64, v: f64, vd: f64) -> f64 {
        match self {
            Self::Pastor => (vd + d * v) / k - (g - y) + (g - x0) * s,
            Self::Ijspeert => (vd - k * (g - y) + d * v) / (g - x0),
        }
    }

    /// The input `u` of the linear system `τ v̇ = −K e − D v + u` (with `e = x − g`) for a
    /// forcing value `f` at phase `s`.
    #[inline]
    #[must_use]
    pub fn input(self, k: f64, s: f64, x0: f64, g: f64, f: f64) -> f64 {
        match self {
            Self::Pastor => k * (f - (g - x0) * s),
            Self::Ijspeert => (g - x0) * f,
        }
    }
}
