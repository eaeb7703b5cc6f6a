//! The physical model of a call, one value: how the tendon's shortening is shared among the
//! segments and how the plate-collision limit (Eq. 3) is treated, with the one table of which
//! quantity is built for which model, spring law and loads.

use super::validate::named_options;
use crate::error::{Error, Result};

/// How the tendon's shortening is shared among the segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LengthModel {
    /// Eq. 17-18: each segment is an axial spring of stiffness `K_eq = sum_v k_v`.
    Paper,
    /// The true minimum of the arm's energy under the tendon (see `exact`).
    Exact,
}

named_options!(LengthModel, "lengths", { Paper => "paper", Exact => "exact" });

/// How the plate-collision limit of Eq. 3 is treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Collisions {
    /// The paper's rule (Sec. III-A): a closed-form tip beyond the limit is moved radially onto
    /// it, keeping its azimuth and the segment length.
    Project,
    /// The true energy minimum on the collision disc (see `exact::disc_minimum`).
    Exact,
    /// Ignore the plates; the closed form must still describe a pose (`|xi| < d`).
    None,
}

named_options!(Collisions, "collisions", {
    Project => "project",
    Exact => "exact",
    None => "none",
});

/// The physical model of a call, validated once when it is made.
///
/// ```
/// use stiffarm::model::{Collisions, LengthModel, Model};
/// let model = Model::new(LengthModel::Exact, Collisions::None).unwrap();
/// assert_eq!(model.lengths(), LengthModel::Exact);
/// assert_eq!(Model::default(), Model::exact());
/// // The paper's radial projection is not an energy minimum to combine exact lengths with.
/// assert!(Model::new(LengthModel::Exact, Collisions::Project).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Model {
    lengths: LengthModel,
    collisions: Collisions,
}

impl Model {
    /// Check that the two choices combine: `lengths='exact'` is the true energy minimum, which
    /// the paper's radial projection (`collisions='project'`) is not.
    pub fn new(lengths: LengthModel, collisions: Collisions) -> Result<Self> {
        if lengths == LengthModel::Exact && collisions == Collisions::Project {
            return Err(Error::InvalidOption {
                argument: "collisions",
                message: "lengths='exact' is the true energy minimum, which with the plate \
                          limit is collisions='exact' (without it, 'none'); the paper's radial \
                          projection ('project') is not an energy minimum to combine it with"
                    .into(),
            });
        }
        Ok(Model {
            lengths,
            collisions,
        })
    }

    /// The paper's model: Eq. 18's springs in series and the radial projection onto the
    /// collision limit (Sec. III-A).
    pub fn paper() -> Self {
        Model {
            lengths: LengthModel::Paper,
            collisions: Collisions::Project,
        }
    }

    /// The exact model: the energy minimum under the tendon with the plates as its bound.
    pub fn exact() -> Self {
        Model {
            lengths: LengthModel::Exact,
            collisions: Collisions::Exact,
        }
    }

    /// Parse and check the options as Python spells them (`'paper'`, `'project'`, ...).
    pub fn parse(lengths: &str, collisions: &str) -> Result<Self> {
        Model::new(lengths.parse()?, collisions.parse()?)
    }

    /// How the tendon's shortening is shared among the segments.
    pub fn lengths(&self) -> LengthModel {
        self.lengths
    }

    /// How the plate-collision limit is treated.
    pub fn collisions(&self) -> Collisions {
        self.collisions
    }

    /// Whether `quantity` is built in this model for an arm with (`linear_springs`) or without
    /// linear springs, with (`loaded`) or without a tip force or gravity: the one place that
    /// says so, and the one error a caller sees where it is not.
    ///
    /// ```
    /// use stiffarm::model::{Model, Quantity};
    /// assert!(Model::exact().supports(Quantity::TipStiffness, false, true).is_ok());
    /// assert!(Model::paper().supports(Quantity::TipStiffness, true, false).is_err());
    /// ```
    pub fn supports(&self, quantity: Quantity, linear_springs: bool, loaded: bool) -> Result<()> {
        use Quantity::*;
        let exact_lengths = self.lengths == LengthModel::Exact;
        let not_built = |argument: &'static str, why: &str| Error::InvalidOption {
            argument,
            message: format!("{} {why}", quantity.name()),
        };
        let (takes_loads, takes_laws) = match quantity {
            Forward | Frames | Jacobian | TipStiffness | TipCompliance => (true, true),
            Hessian | TipStiffnessJacobian => (false, true),
            _ => (false, false),
        };
        if loaded && !takes_loads {
            return Err(not_built(
                "tip_force",
                "is built on the unloaded equilibrium; under loads forward, frames, jacobian, \
                 tip_stiffness and tip_compliance are built so far",
            ));
        }
        if !linear_springs && !takes_laws {
            return Err(not_built(
                "spring_law",
                "needs linear springs (the paper's closed forms); under a nonlinear law \
                 forward, frames, jacobian, hessian, tip_stiffness, tip_compliance and \
                 tip_stiffness_jacobian are built so far",
            ));
        }
        let needs_exact_lengths = matches!(
            quantity,
            TipStiffness | TipCompliance | TipStiffnessJacobian
        ) || ((loaded || !linear_springs) && takes_loads)
            || (!linear_springs && quantity == Hessian);
        if needs_exact_lengths && !exact_lengths {
            let why = if loaded {
                "under a load is the minimum of the total potential, which Eq. 18's springs \
                 in series are not"
            } else if !linear_springs {
                "with a nonlinear spring law has no closed form (Eq. 18 is for linear springs \
                 in series)"
            } else {
                "is the stiffness of the energy minimum, which Eq. 18's springs in series are \
                 not"
            };
            return Err(not_built(
                "model",
                &format!("{why}: it needs lengths='exact' (Model.exact())"),
            ));
        }
        if quantity == Hessian && !exact_lengths && self.collisions == Collisions::Exact {
            return Err(not_built(
                "model",
                "with the paper's lengths is built for its projection onto the plate limit or \
                 no limit: collisions='project' or 'none' (or Model.exact())",
            ));
        }
        Ok(())
    }
}

impl Default for Model {
    /// The exact model: every quantity, spring law and load is built in it.
    fn default() -> Self {
        Model::exact()
    }
}

/// What a call computes, as [`Model::supports`] knows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The equilibrium pose.
    Forward,
    /// Every plate's frame.
    Frames,
    /// The paper's `A` and `B` (Eq. 15-16).
    EquilibriumMatrices,
    /// The paper's `M` (Eq. 19).
    ControlMatrix,
    /// `dM/dK`.
    ControlMatrixDerivative,
    /// `dxi/dK` (Eq. 26).
    TipSensitivity,
    /// The pose's first derivatives.
    Jacobian,
    /// The tip position's second derivatives.
    Hessian,
    /// Twist and shear stability.
    Stability,
    /// The tip stiffness.
    TipStiffness,
    /// The tip compliance.
    TipCompliance,
    /// The tip stiffness's derivatives in the springs.
    TipStiffnessJacobian,
    /// One segment's energy over tip positions (Eq. 13).
    EnergyLandscape,
    /// The stiffness that holds the tip at a target.
    StiffnessSolve,
    /// The reachable workspace's boundary.
    Reach,
    /// The stiffness controller and its simulation.
    Controller,
}

impl Quantity {
    /// The name a caller knows it by.
    pub fn name(self) -> &'static str {
        use Quantity::*;
        match self {
            Forward => "forward",
            Frames => "frames",
            EquilibriumMatrices => "equilibrium_matrices",
            ControlMatrix => "control_matrix",
            ControlMatrixDerivative => "control_matrix_derivative",
            TipSensitivity => "tip_sensitivity",
            Jacobian => "jacobian",
            Hessian => "hessian",
            Stability => "stability",
            TipStiffness => "tip_stiffness",
            TipCompliance => "tip_compliance",
            TipStiffnessJacobian => "tip_stiffness_jacobian",
            EnergyLandscape => "energy_landscape",
            StiffnessSolve => "the stiffness solve",
            Reach => "reachable (the workspace boundary)",
            Controller => "the stiffness controller",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [Quantity; 16] = [
        Quantity::Forward,
        Quantity::Frames,
        Quantity::EquilibriumMatrices,
        Quantity::ControlMatrix,
        Quantity::ControlMatrixDerivative,
        Quantity::TipSensitivity,
        Quantity::Jacobian,
        Quantity::Hessian,
        Quantity::Stability,
        Quantity::TipStiffness,
        Quantity::TipCompliance,
        Quantity::TipStiffnessJacobian,
        Quantity::EnergyLandscape,
        Quantity::StiffnessSolve,
        Quantity::Reach,
        Quantity::Controller,
    ];

    #[test]
    fn the_exact_model_builds_every_quantity_for_linear_springs_without_loads() {
        for quantity in ALL {
            assert!(
                Model::exact().supports(quantity, true, false).is_ok(),
                "{quantity:?}"
            );
        }
    }

    #[test]
    fn the_paper_model_has_no_tip_stiffness_and_no_loads() {
        let paper = Model::paper();
        for quantity in [Quantity::TipStiffness, Quantity::TipStiffnessJacobian] {
            let error = paper.supports(quantity, true, false).unwrap_err();
            assert_eq!(error.argument(), Some("model"));
        }
        let error = paper.supports(Quantity::Forward, true, true).unwrap_err();
        assert_eq!(error.argument(), Some("model"));
        assert!(paper.supports(Quantity::Forward, true, false).is_ok());
    }

    #[test]
    fn loads_and_laws_are_refused_where_no_model_builds_them() {
        for model in [Model::paper(), Model::exact()] {
            let loaded = model.supports(Quantity::Stability, true, true).unwrap_err();
            assert_eq!(loaded.argument(), Some("tip_force"));
            let law = model
                .supports(Quantity::ControlMatrix, false, false)
                .unwrap_err();
            assert_eq!(law.argument(), Some("spring_law"));
        }
    }

    #[test]
    fn exact_lengths_do_not_combine_with_the_projection() {
        assert!(Model::parse("exact", "project").is_err());
        assert!(Model::parse("exact", "none").is_ok());
        assert!(Model::parse("approx", "none").is_err());
        let error = Model::parse("paper", "radial").unwrap_err();
        assert_eq!(error.argument(), Some("collisions"));
    }
}
