//! The one list of the vectorised quantities: which kernel computes each [`ModelQuantity`]
//! that runs over batches. A caller hands a [`QuantityVisitor`] that is generic over the
//! kernel, so the list exists once, here (with the names in [`ModelQuantity::name`]).

use super::arm_kernel::Quantity;
use super::derivatives::{
    ControlMatrix, ControlMatrixDerivative, Hessian, Jacobian, LoadedJacobian, TipSensitivity,
};
use super::forward::{Forward, Frames};
use super::segments::{Equilibrium, Stability};
use super::tip_stiffness::{Compliance, Stiffness, TipMatrix, TipStiffnessJacobian};
use crate::loaded::TendonHold;
use crate::model::Quantity as ModelQuantity;

/// What to do with the kernel of a quantity, whichever it is.
pub(crate) trait QuantityVisitor {
    type Output;
    fn visit<Q: Quantity + Send>(self, quantity: Q) -> Self::Output;
}

/// Hand `visitor` the kernel of `quantity` (`hold` for the tip quantities; `loaded_engine`
/// where the Jacobian is to be taken through the loaded equilibrium's stationarity: under
/// loads or a nonlinear spring law). `None` for a quantity that is not vectorised.
pub(crate) fn visit_quantity<V: QuantityVisitor>(
    quantity: ModelQuantity,
    hold: TendonHold,
    loaded_engine: bool,
    visitor: V,
) -> Option<V::Output> {
    use ModelQuantity as Q;
    Some(match quantity {
        Q::Forward => visitor.visit(Forward),
        Q::Frames => visitor.visit(Frames),
        Q::EquilibriumMatrices => visitor.visit(Equilibrium),
        Q::ControlMatrix => visitor.visit(ControlMatrix),
        Q::ControlMatrixDerivative => visitor.visit(ControlMatrixDerivative),
        Q::TipSensitivity => visitor.visit(TipSensitivity),
        Q::Jacobian if loaded_engine => visitor.visit(LoadedJacobian),
        Q::Jacobian => visitor.visit(Jacobian),
        Q::Hessian => visitor.visit(Hessian),
        Q::Stability => visitor.visit(Stability),
        Q::TipStiffness => visitor.visit(TipMatrix::<Stiffness>::new(hold)),
        Q::TipCompliance => visitor.visit(TipMatrix::<Compliance>::new(hold)),
        Q::TipStiffnessJacobian => visitor.visit(TipStiffnessJacobian { hold }),
        Q::EnergyLandscape | Q::StiffnessSolve | Q::Reach | Q::Controller => return None,
    })
}

/// The vectorised quantities, in the order the binding lists them.
pub(crate) const VECTORISED: [ModelQuantity; 12] = [
    ModelQuantity::Forward,
    ModelQuantity::Frames,
    ModelQuantity::EquilibriumMatrices,
    ModelQuantity::ControlMatrix,
    ModelQuantity::ControlMatrixDerivative,
    ModelQuantity::TipSensitivity,
    ModelQuantity::Jacobian,
    ModelQuantity::Hessian,
    ModelQuantity::Stability,
    ModelQuantity::TipStiffness,
    ModelQuantity::TipCompliance,
    ModelQuantity::TipStiffnessJacobian,
];

#[cfg(test)]
mod tests {
    use super::*;

    struct Named;
    impl QuantityVisitor for Named {
        type Output = Vec<&'static str>;
        fn visit<Q: Quantity + Send>(self, _: Q) -> Self::Output {
            Vec::new()
        }
    }

    #[test]
    fn every_listed_quantity_has_a_kernel_and_no_other_does() {
        for quantity in VECTORISED {
            assert!(visit_quantity(quantity, TendonHold::Length, false, Named).is_some());
        }
        for other in [
            ModelQuantity::EnergyLandscape,
            ModelQuantity::StiffnessSolve,
            ModelQuantity::Reach,
            ModelQuantity::Controller,
        ] {
            assert!(visit_quantity(other, TendonHold::Length, false, Named).is_none());
        }
    }
}
