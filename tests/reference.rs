//! The references are C⁴ with exact derivatives up to order 4.

use flexjoint::reference::Reference;
use nalgebra::Vector2;

/// Each derivative of order k + 1 against a central difference of order k.
fn check_derivatives(reference: &Reference<2>, times: &[f64]) {
    let h = 1e-5;
    for &t in times {
        let (before, at, after) = (reference.jet(t - h), reference.jet(t), reference.jet(t + h));
        for k in 0..4 {
            let fd = (after.d[k] - before.d[k]) / (2.0 * h);
            let scale = 1.0 + at.d[k + 1].norm();
            assert!(
                (fd - at.d[k + 1]).norm() <= 1e-7 * scale,
                "{} at t = {t}: d{} = {} but finite difference {}",
                reference.name(),
                k + 1,
                at.d[k + 1],
                fd
            );
        }
    }
}

#[test]
fn the_sinusoid_is_arm_md_with_exact_derivatives() {
    let r = Reference::<2>::paper();
    let t = 0.7;
    assert_eq!(
        *r.jet(t).position(),
        Vector2::new(0.5 * t.sin(), 0.4 * (1.5 * t).sin())
    );
    let fourth = Vector2::new(0.5 * t.sin(), 0.4 * 1.5f64.powi(4) * (1.5 * t).sin());
    assert!((r.jet(t).d[4] - fourth).norm() < 1e-15);
    check_derivatives(&r, &[0.0, 0.3, 1.7, 4.2, 9.9]);
}

#[test]
fn the_rest_to_rest_move_is_c4_and_starts_and_ends_at_rest() {
    let r = Reference::<2>::rest_to_rest(2.0);
    let Reference::RestToRest { goal, .. } = r else {
        unreachable!()
    };
    assert_eq!(*r.jet(0.0).position(), Vector2::zeros());
    assert!((r.jet(2.0).position() - goal).norm() < 1e-15);
    assert_eq!(*r.jet(5.0).position(), goal);
    for t in [0.0, 2.0, -1.0, 3.0] {
        for k in 1..=4 {
            assert!(
                r.jet(t).d[k].norm() < 1e-12,
                "derivative {k} at t = {t} is {}",
                r.jet(t).d[k]
            );
        }
    }
    check_derivatives(&r, &[0.1, 0.5, 1.0, 1.37, 1.9]);
    // Halfway, by symmetry of the shape.
    assert!((r.jet(1.0).position() - goal * 0.5).norm() < 1e-15);
}
