//! The Newton variants against each other on a small stiff stack: the Krylov solve converges to
//! the answer of the sparse LU, modified Newton forms fewer matrices than it iterates, and the
//! step profile counts what the step did.

use ballast_contact::NormalDamping;
use ballast_geom::{Polygon, Vec2};
use ballast_integrate::*;

mod common;

fn material() -> Material {
    common::stone(2600.0, 1e8, NormalDamping::Restitution(0.5), 0.6, 0.005)
}

fn body(shape: Polygon, kind: BodyKind) -> BodyDef {
    BodyDef::new(shape, 0, kind)
}

fn rectangle(x0: f64, y0: f64, w: f64, h: f64) -> Polygon {
    Polygon::try_new(vec![
        Vec2::new(x0, y0),
        Vec2::new(x0 + w, y0),
        Vec2::new(x0 + w, y0 + h),
        Vec2::new(x0, y0 + h),
    ])
    .unwrap()
}

/// Three blocks stacked on a floor, each resting on the one below (a coupled system: the
/// top block's weight reaches the floor through the two below it).
fn stack() -> World {
    let mut world = World::new(
        vec![material()],
        Vec2::new(0.0, -9.81),
        DetectionSettings::default(),
    )
    .unwrap();
    world
        .add_body(body(rectangle(-1.0, -0.2, 2.0, 0.2), BodyKind::Fixed))
        .unwrap();
    let sink = 2e-6;
    for k in 0..3 {
        let y = k as f64 * (0.05 - sink) - sink;
        let x = 0.003 * k as f64;
        world
            .add_body(body(rectangle(x - 0.05, y, 0.1, 0.05), BodyKind::Dynamic))
            .unwrap();
    }
    world
}

fn run(mode: JacobianMode, h: f64, steps: usize) -> (World, Integrator) {
    let mut world = stack();
    let settings = NewtonSettings {
        residual_tolerance: 1e-8,
        increment_tolerance: 1e-13,
        ..NewtonSettings::default()
    };
    let mut integrator = Integrator::new(Method::Park(mode), settings);
    integrator.set_profiling(true);
    for _ in 0..steps {
        integrator.step(&mut world, h).unwrap();
    }
    (world, integrator)
}

#[test]
fn krylov_reaches_the_answer_of_the_sparse_lu() {
    // h omega about 3 on the lightest contact: block Jacobi would need many iterations here.
    let h = 2e-4;
    let (lu, lu_integrator) = run(JacobianMode::Full, h, 40);
    let (krylov, krylov_integrator) = run(JacobianMode::Krylov, h, 40);
    for (a, b) in lu.states().iter().zip(krylov.states()) {
        assert!((a.position - b.position).length() < 1e-9, "{a:?} {b:?}");
        assert!((a.angle - b.angle).abs() < 1e-7, "{a:?} {b:?}");
    }
    let inner = krylov_integrator.profile().inner_iterations;
    assert!(inner > 0, "the Krylov solve ran");
    assert_eq!(lu_integrator.profile().inner_iterations, 0);
    let per_step = |i: &Integrator| i.profile().newton_iterations as f64 / i.profile().steps as f64;
    // Both solve the coupled system: a handful of iterations per step, not block Jacobi's
    // dozens.
    assert!(
        per_step(&krylov_integrator) < 6.0,
        "{}",
        per_step(&krylov_integrator)
    );
}

#[test]
fn modified_newton_forms_fewer_matrices_than_it_iterates() {
    let (_, integrator) = run(JacobianMode::Block, 5e-5, 40);
    let p = integrator.profile();
    assert_eq!(p.steps, 40);
    assert!(p.newton_iterations > 0);
    assert!(
        p.jacobian_updates < p.newton_iterations,
        "{} matrices for {} iterations",
        p.jacobian_updates,
        p.newton_iterations
    );
    // Every iteration evaluates the forces, plus the final evaluation of each step.
    assert!(p.force_evaluations >= p.newton_iterations + p.steps);
    for stage in [
        Stage::Forces,
        Stage::Jacobian,
        Stage::LinearSolve,
        Stage::NearLevel,
    ] {
        assert!(p.time(stage) > std::time::Duration::ZERO, "{stage:?}");
    }
}

#[test]
fn a_matrix_formed_every_iteration_gives_the_same_answer() {
    let h = 5e-5;
    let (reused, _) = run(JacobianMode::Block, h, 40);
    let mut world = stack();
    let settings = NewtonSettings {
        residual_tolerance: 1e-8,
        increment_tolerance: 1e-13,
        reuse_jacobian: false,
        ..NewtonSettings::default()
    };
    let mut integrator = Integrator::new(Method::Park(JacobianMode::Block), settings);
    for _ in 0..40 {
        integrator.step(&mut world, h).unwrap();
    }
    for (a, b) in reused.states().iter().zip(world.states()) {
        assert!((a.position - b.position).length() < 1e-9, "{a:?} {b:?}");
    }
}

/// Where contacts keep opening, closing and changing friction mode (a thrown pile landing), a
/// status change at an iterate forms the matrix again from derivatives at that iterate. After
/// such an iterate the next evaluation computes its derivatives with its forces: the same
/// iterates, bitwise, with fewer evaluations than evaluating the derivatives only on demand.
#[test]
fn derivatives_after_a_change_save_evaluations_and_change_nothing() {
    let run = |mode: JacobianMode, steps: usize, derivatives_after_a_change: bool| {
        let mut world = World::new(
            vec![common::stone(
                2700.0,
                2e6,
                NormalDamping::Restitution(0.5),
                0.6,
                0.004,
            )],
            Vec2::new(0.0, -9.81),
            DetectionSettings::for_method(Method::Park(mode)),
        )
        .unwrap();
        common::throw_pile(&mut world);
        let settings = NewtonSettings {
            derivatives_after_a_change,
            ..NewtonSettings::default()
        };
        let mut integrator = Integrator::new(Method::Park(mode), settings);
        for _ in 0..steps {
            integrator.step(&mut world, 3e-4).unwrap();
        }
        let p = integrator.profile();
        // Each iteration evaluates once, and each step once more at its end: the rest are
        // evaluations made only for the derivatives.
        let second_evaluations = p.force_evaluations - p.newton_iterations - p.steps;
        (world, p.jacobian_updates - p.steps, second_evaluations)
    };
    // The coupled Jacobians hold the contacts' statuses while iterating and check them after
    // (the frozen active set): the evaluation of a check has no derivatives either way.
    for mode in [JacobianMode::Full, JacobianMode::Krylov] {
        let (on, _, _) = run(mode, 200, true);
        let (off, _, _) = run(mode, 200, false);
        assert_eq!(on.states(), off.states(), "{mode:?}");
    }
    let (on, formed_again, second_on) = run(JacobianMode::Block, 500, true);
    let (off, formed_again_off, second_off) = run(JacobianMode::Block, 500, false);
    assert_eq!(on.states(), off.states());
    assert_eq!(formed_again, formed_again_off);
    // One matrix at the start of each step; the others follow a change of status or a stall.
    assert!(
        formed_again > 200,
        "the pile must change statuses: {formed_again} matrices formed again"
    );
    assert!(
        second_on < second_off,
        "{second_on} second evaluations with the derivatives after a change, {second_off} without"
    );
}

/// The block diagonal summed per body over its contacts (in parallel, from the evaluation's
/// incidence) is bitwise the serial scatter in element order, on a stack with friction (so
/// the blocks are unsymmetric) and with a guide holding a DOF.
#[test]
fn the_block_diagonal_per_body_is_the_serial_scatter() {
    let (world, _) = run(JacobianMode::Block, 5e-5, 20);
    assert!(world.elements().as_slice().len() >= 6, "the stack touches");
    let mut evaluation = Evaluation::default();
    let alpha = 3e4;
    world.evaluate(
        world.states(),
        world.time(),
        5e-5,
        Jacobians::Stiffness { alpha },
        &mut evaluation,
    );
    let bodies = world.dof_bodies().to_vec();
    let mut slot = vec![u32::MAX; world.bodies().len()];
    for (k, &b) in bodies.iter().enumerate() {
        slot[b as usize] = k as u32;
    }
    let diagonal: Vec<f64> = bodies
        .iter()
        .flat_map(|&b| {
            let body = &world.bodies()[b as usize];
            let a2 = alpha * alpha;
            [a2 * body.mass, a2 * body.mass, a2 * body.inertia]
        })
        .collect();
    for held in [vec![], {
        let mut h = vec![false; diagonal.len()];
        h[5] = true;
        h
    }] {
        let mut per_body = BlockDiagonal::default();
        per_body.assemble(&evaluation, &diagonal, &held, &bodies);
        let mut serial = BlockDiagonal::default();
        let own = world
            .elements()
            .as_slice()
            .iter()
            .zip(&evaluation.stiffness)
            .flat_map(|(e, k)| {
                let own = k.own_blocks();
                [
                    (slot[e.key.vertex_body as usize], own.vertex),
                    (slot[e.key.edge_body as usize], own.edge),
                ]
            });
        serial.assemble_from(&diagonal, &held, own);
        assert_eq!(per_body.dofs(), serial.dofs());
        for k in 0..bodies.len() {
            for g in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] {
                let (a, b) = (per_body.apply_inverse(k, g), serial.apply_inverse(k, g));
                assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "body {k}");
            }
        }
    }
}
