//! The rapier world of one robot: the bodies, colliders and joints built from the description
//! (with the lumped link masses and the leg extensions), and placing the robot at a pose.

use super::*;

/// A leg joint in either joint model.
#[derive(Debug, Clone, Copy)]
pub(super) enum JointRef {
    /// Multibody joint and the child's link id in the multibody.
    Multibody(MultibodyJointHandle, usize),
    Impulse(ImpulseJointHandle),
}

#[derive(Debug, Clone, Copy)]
pub(super) struct LegHandles {
    /// Coxa, femur, tibia bodies.
    pub(super) bodies: [RigidBodyHandle; 3],
    pub(super) joints: [JointRef; 3],
    pub(super) femur_capsule: ColliderHandle,
    pub(super) tibia_capsule: ColliderHandle,
    pub(super) foot: ColliderHandle,
}

/// The rapier world of one robot.
pub(super) struct Rig {
    pub(super) world: PhysicsWorld,
    pub(super) trunk: RigidBodyHandle,
    pub(super) legs: [LegHandles; 4],
    /// Extension (femur, tibia) the geometry currently has, mm, per leg.
    pub(super) applied_ext_mm: [[f64; 2]; 4],
    /// Extension the link capsules were last built for, mm.
    pub(super) shaped_ext_mm: [[f64; 2]; 4],
}

/// One part's mass, centre of mass (m) and inertia about it (kg·m²), in its body's frame.
pub(super) type Part = (f64, V, nalgebra::Matrix3<f64>);

/// Mass properties of a leg part, mirrored for right legs and shifted by `offset_m`.
pub(super) fn part(m: &BodyMass, mirrored: bool, offset_m: V3) -> Part {
    let s = if mirrored { -1.0 } else { 1.0 };
    let [xx, yy, zz, xy, xz, yz] = m.inertia_kg_m2;
    let i = nalgebra::Matrix3::new(xx, s * xy, s * xz, s * xy, yy, yz, s * xz, yz, zz);
    let com = V::new(s * m.com_m[0], m.com_m[1], m.com_m[2]) + V::from(offset_m);
    (m.mass_kg, com, i)
}

/// Lump parts into one rigid body's mass properties (parallel-axis theorem).
pub(super) fn lump(parts: &[Part]) -> MassProperties {
    let mass: f64 = parts.iter().map(|p| p.0).sum();
    let mut com = V::zeros();
    for (m, c, _) in parts {
        com += c * (*m / mass);
    }
    let mut inertia = nalgebra::Matrix3::zeros();
    for (m, c, i) in parts {
        let d = c - com;
        inertia += i
            + (nalgebra::Matrix3::from_diagonal_element(d.norm_squared()) - d * d.transpose()) * *m;
    }
    let col = |k: usize| v3(inertia.column(k).into_owned());
    MassProperties::with_inertia_matrix(
        v3(com),
        mass as Real,
        Matrix::from_cols(col(0), col(1), col(2)),
    )
}

impl Rig {
    pub(super) fn femur_mass(
        desc: &RobotDescription,
        mirrored: bool,
        ext_f_m: f64,
    ) -> MassProperties {
        let l = &desc.leg;
        lump(&[
            part(&l.femur_upper, mirrored, [0.0; 3]),
            part(
                &l.femur_lower,
                mirrored,
                [0.0, 0.0, -l.femur_slide_origin_m - ext_f_m],
            ),
        ])
    }

    pub(super) fn tibia_mass(
        desc: &RobotDescription,
        mirrored: bool,
        ext_t_m: f64,
    ) -> MassProperties {
        let l = &desc.leg;
        lump(&[
            part(&l.tibia_upper, mirrored, [0.0; 3]),
            part(
                &l.tibia_lower,
                mirrored,
                [0.0, 0.0, -l.tibia_slide_origin_m - ext_t_m],
            ),
        ])
    }

    /// Femur capsule (femur axis to knee) and tibia capsule (knee to just above the foot sphere,
    /// so the foot is what touches the ground), as (centre z, half height) in the link frames.
    pub(super) fn capsules(desc: &RobotDescription, ext_m: [f64; 2]) -> [(f64, f64); 2] {
        let l = &desc.leg;
        let femur = l.femur_length_m + ext_m[0];
        let tibia_end = l.tibia_to_foot_centre_m + ext_m[1] - l.tibia_collision.radius_m - 0.005;
        [
            (-femur / 2.0, femur / 2.0),
            (-tibia_end / 2.0, tibia_end / 2.0),
        ]
    }

    pub(super) fn build(
        desc: &RobotDescription,
        config: &WorldConfig,
        ground: &Ground,
        pose: &StartPose,
        ext_mm: [[f64; 2]; 4],
    ) -> Rig {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -GRAVITY_M_S2 as Real);
        let ip = &mut world.integration_parameters;
        ip.dt = config.dt_s as Real;
        ip.num_solver_iterations = config.solver_iterations.max(1);
        // Warm-started joints converge much better for a stiff chain of light links.
        ip.warmstart_joints = true;
        // Nothing here is fast or thin enough to tunnel at 2 ms: no CCD.
        ip.max_ccd_substeps = 0;
        // Speculative contacts within 1 cm (rapier's default is 2 cm): standing, the tibia
        // capsules' lower ends are ~16 mm above the ground, and at 2 cm each is a contact
        // constraint on the multibody every step (8 instead of 4, ~10 % of the step). 1 cm is
        // still 5 steps of a 1 m/s approach at 2 ms.
        ip.normalized_prediction_distance = 0.01;

        let floor = world.insert_body(RigidBodyBuilder::fixed());
        for (shape, position) in ground.shapes() {
            world.insert_collider(
                ColliderBuilder::new(shape)
                    .position(position)
                    .collision_groups(InteractionGroups::new(
                        Group::GROUP_2,
                        Group::ALL,
                        InteractionTestMode::And,
                    ))
                    .friction(1.0)
                    .friction_combine_rule(CoefficientCombineRule::Multiply)
                    .restitution(desc.contact.restitution as Real),
                Some(floor),
            );
        }

        let trunk_builder = if config.on_stand_clearance_m.is_some() {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        };
        let t = &desc.trunk;
        // The trunk without its coxa servos (they ride on the coxa bodies).
        let mut trunk_parts = vec![part(&t.mass, false, [0.0; 3])];
        for mount in &desc.legs {
            let (m, c, i) = part(
                &desc.leg.coxa_servo,
                mount.mirrored,
                mount.coxa_axis_point_m,
            );
            trunk_parts.push((-m, c, -i));
        }
        let trunk = world.insert_body(
            trunk_builder
                .can_sleep(false)
                .additional_mass_properties(lump(&trunk_parts)),
        );
        let link_collider = |shape: SharedShape, mu: f64| {
            // The robot's colliders touch the ground only (no self-collision).
            ColliderBuilder::new(shape)
                .collision_groups(InteractionGroups::new(
                    Group::GROUP_1,
                    Group::GROUP_2,
                    InteractionTestMode::And,
                ))
                .density(0.0)
                .friction(mu as Real)
                .friction_combine_rule(CoefficientCombineRule::Multiply)
                .restitution(desc.contact.restitution as Real)
        };
        let mu_link = desc.contact.link_friction;
        let [sx, sy, sz] = t.collision.size_m;
        world.insert_collider(
            link_collider(
                SharedShape::cuboid((sx / 2.0) as Real, (sy / 2.0) as Real, (sz / 2.0) as Real),
                mu_link,
            )
            .translation(v3(t.collision.centre_m)),
            Some(trunk),
        );

        let l = &desc.leg;
        let mut legs = Vec::with_capacity(4);
        for (leg, mount) in desc.legs.iter().enumerate() {
            let ext_m = [ext_mm[leg][0] / 1000.0, ext_mm[leg][1] / 1000.0];
            let m = mount.mirrored;
            let coxa = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(lump(&[
                        part(&l.coxa, m, [0.0; 3]),
                        part(&l.coxa_servo, m, [0.0; 3]),
                    ])),
            );
            let femur = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(Self::femur_mass(desc, m, ext_m[0])),
            );
            let tibia = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(Self::tibia_mass(desc, m, ext_m[1])),
            );
            let [(fc, fh), (tc, th)] = Self::capsules(desc, ext_m);
            let femur_capsule = world.insert_collider(
                link_collider(
                    SharedShape::capsule_z(fh as Real, l.femur_collision.radius_m as Real),
                    mu_link,
                )
                .translation(Vector::new(0.0, 0.0, fc as Real)),
                Some(femur),
            );
            let tibia_capsule = world.insert_collider(
                link_collider(
                    SharedShape::capsule_z(th as Real, l.tibia_collision.radius_m as Real),
                    mu_link,
                )
                .translation(Vector::new(0.0, 0.0, tc as Real)),
                Some(tibia),
            );
            let foot = world.insert_collider(
                link_collider(
                    SharedShape::ball(l.foot_radius_m as Real),
                    desc.contact.foot_friction,
                )
                .translation(Vector::new(
                    0.0,
                    0.0,
                    (-l.tibia_to_foot_centre_m - ext_m[1]) as Real,
                )),
                Some(tibia),
            );
            let anchors = [
                mount.coxa_axis_point_m,
                [0.0, 0.0, -l.coxa_length_m],
                [0.0, 0.0, -l.femur_length_m - ext_m[0]],
            ];
            let parents = [trunk, coxa, femur];
            let children = [coxa, femur, tibia];
            let mut joints = Vec::with_capacity(3);
            for j in 0..3 {
                let js = &l.joints[j];
                let mut joint = RevoluteJointBuilder::new(v3(js.axis))
                    .local_anchor1(v3(anchors[j]))
                    .local_anchor2(Vector::ZERO)
                    .motor_model(MotorModel::ForceBased)
                    .contacts_enabled(false);
                if config.joint_limits {
                    joint = joint.limits([js.limits_rad[0] as Real, js.limits_rad[1] as Real]);
                }
                let multibody = match config.joint_model {
                    JointModel::Multibody => true,
                    JointModel::Impulse => false,
                    JointModel::Hybrid => j > 0,
                };
                let r = match multibody {
                    true => {
                        // Insertion cannot fail: each child is new and has no parent yet.
                        let h = world
                            .multibody_joints
                            .insert(parents[j], children[j], joint, true)
                            .unwrap_or_else(|| unreachable!("multibody joint rejected"));
                        let id = world.multibody_joints.get(h).map_or(0, |(_, id)| id);
                        JointRef::Multibody(h, id)
                    }
                    false => JointRef::Impulse(world.impulse_joints.insert(
                        parents[j],
                        children[j],
                        joint,
                        true,
                    )),
                };
                joints.push(r);
            }
            let joints = [joints[0], joints[1], joints[2]];
            legs.push(LegHandles {
                bodies: [coxa, femur, tibia],
                joints,
                femur_capsule,
                tibia_capsule,
                foot,
            });
        }
        let legs = [legs[0], legs[1], legs[2], legs[3]];
        for leg in &legs {
            if let JointRef::Multibody(handle, _) = leg.joints[2] {
                if let Some((mb, _)) = world.multibody_joints.get_mut(handle) {
                    mb.set_explicit_coriolis(config.explicit_coriolis);
                    mb.set_skip_unchanged_kinematics(config.skip_unchanged_kinematics);
                }
            }
        }
        let mut rig = Rig {
            world,
            trunk,
            legs,
            applied_ext_mm: ext_mm,
            shaped_ext_mm: ext_mm,
        };
        rig.place(desc, config, ground, pose);
        rig
    }

    /// Put the joints at `pose` and the trunk where the lowest foot touches the ground (or on
    /// the stand).
    pub(super) fn place(
        &mut self,
        desc: &RobotDescription,
        config: &WorldConfig,
        ground: &Ground,
        pose: &StartPose,
    ) {
        let [roll, pitch] = pose.tilt_rad;
        // On a slope the robot starts tilted with the ground, its legs at the pose.
        let rot = ground.start_rotation()
            * Rotation::from_axis_angle(Vector::Y, roll as Real)
            * Rotation::from_axis_angle(Vector::X, pitch as Real);
        self.set_trunk_and_joints(desc, Pose::from_parts(Vector::ZERO, rot), &pose.joints_rad);
        // The trunk height that puts the lowest foot (relative to the ground under it) on the
        // ground: the largest of (ground height − foot bottom relative to the trunk origin).
        // The foot sphere clears the ground near it (rough cells within its radius; a slope's
        // tilted normal needs r/cos θ above the plane).
        let r = desc.leg.foot_radius_m;
        let sphere = r * ground.clearance_factor();
        let mut lift = f64::NEG_INFINITY;
        for leg in &self.legs {
            if let Some(c) = self.world.colliders.get(leg.foot) {
                if let Some(p) = c.position_wrt_parent() {
                    if let Some(body) = self.world.bodies.get(leg.bodies[2]) {
                        let foot = (body.position() * *p).translation;
                        let bottom = f64::from(foot.z) - sphere;
                        let under = ground.highest_near(f64::from(foot.x), f64::from(foot.y), r);
                        lift = lift.max(under - bottom);
                    }
                }
            }
        }
        let clearance = config.on_stand_clearance_m.unwrap_or(0.0005);
        let z = clearance + lift;
        self.set_trunk_and_joints(
            desc,
            Pose::from_parts(Vector::new(0.0, 0.0, z as Real), rot),
            &pose.joints_rad,
        );
    }

    /// Body poses of every leg link for a trunk pose and joint angles (forward kinematics).
    pub(super) fn link_poses(
        desc: &RobotDescription,
        trunk_pose: Pose,
        joints_rad: &[f64; JOINTS],
        ext_mm: [[f64; 2]; 4],
    ) -> [[Pose; 3]; 4] {
        let l = &desc.leg;
        std::array::from_fn(|leg| {
            let anchors = [
                desc.legs[leg].coxa_axis_point_m,
                [0.0, 0.0, -l.coxa_length_m],
                [0.0, 0.0, -l.femur_length_m - ext_mm[leg][0] / 1000.0],
            ];
            let mut pose = trunk_pose;
            let mut out = [Pose::IDENTITY; 3];
            for j in 0..3 {
                let r = Rotation::from_axis_angle(
                    v3(l.joints[j].axis),
                    joints_rad[3 * leg + j] as Real,
                );
                pose *= Pose::from_parts(v3(anchors[j]), r);
                out[j] = pose;
            }
            out
        })
    }

    pub(super) fn set_trunk_and_joints(
        &mut self,
        desc: &RobotDescription,
        trunk_pose: Pose,
        joints_rad: &[f64; JOINTS],
    ) {
        let still = |rb: &mut RigidBody, pose: Pose| {
            rb.set_position(pose, true);
            rb.set_linvel(Vector::ZERO, true);
            rb.set_angvel(Vector::ZERO, true);
        };
        if let Some(rb) = self.world.bodies.get_mut(self.trunk) {
            still(rb, trunk_pose);
        }
        let poses = Self::link_poses(desc, trunk_pose, joints_rad, self.applied_ext_mm);
        for (leg, h) in self.legs.iter().enumerate() {
            for j in 0..3 {
                if let Some(rb) = self.world.bodies.get_mut(h.bodies[j]) {
                    still(rb, poses[leg][j]);
                }
            }
        }
        // Each multibody (one for the robot, or one per leg): joint coordinates to the pose and
        // the root's pose from its rigid body.
        for leg in 0..4 {
            let JointRef::Multibody(handle, _) = self.legs[leg].joints[2] else {
                continue;
            };
            let Some((mb, _)) = self.world.multibody_joints.get_mut(handle) else {
                continue;
            };
            let mut disp: Vec<Real> = vec![0.0; mb.ndofs()];
            for (other, h) in self.legs.iter().enumerate() {
                for j in 0..3 {
                    if let JointRef::Multibody(_, id) = h.joints[j] {
                        if let Some(link) = mb.link(id) {
                            if link.rigid_body_handle() == h.bodies[j] {
                                let q = link.joint().coords()[3];
                                disp[link.assembly_id()] = joints_rad[3 * other + j] as Real - q;
                            }
                        }
                    }
                }
            }
            mb.apply_displacements(&disp);
            mb.generalized_velocity_mut().fill(0.0);
            mb.forward_kinematics(&self.world.bodies, true);
            mb.update_rigid_bodies(&mut self.world.bodies, true);
        }
    }
}
