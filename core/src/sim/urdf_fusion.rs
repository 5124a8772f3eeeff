//! Fuses the links that a URDF attaches by fixed joints into their parents before the robot
//! becomes a rapier multibody: one rigid body with the combined mass, centre of mass and
//! inertia, the child's collision and visual shapes moved into the parent's frame, and the
//! child's own joints re-parented. The dynamics are the same (the parts never move relative to
//! each other), but every multibody link costs a share of each solver substep's mass matrix,
//! fixed or not. What was fused, and where its frame now sits, is returned, so a caller can
//! still find a fused link (the Panda's hand) by name.
//!
//! Units: metres, kilograms, kg·m². URDF poses are xyz plus fixed-axis roll–pitch–yaw.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rapier3d_urdf::urdf_rs::{Inertia, Inertial, JointType, Pose, Robot, Vec3};

/// A link that no longer exists on its own: its frame is `offset` in the frame of `into`.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedLink {
    pub name: String,
    pub into: String,
    pub offset: Isometry3<f64>,
}

/// The URDF pose as an isometry (R = Rz(yaw)·Ry(pitch)·Rx(roll), as the URDF specification says).
pub fn pose_to_isometry(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(pose.xyz[0], pose.xyz[1], pose.xyz[2]),
        UnitQuaternion::from_euler_angles(pose.rpy[0], pose.rpy[1], pose.rpy[2]),
    )
}

fn isometry_to_pose(iso: &Isometry3<f64>) -> Pose {
    let (roll, pitch, yaw) = iso.rotation.euler_angles();
    let t = iso.translation.vector;
    Pose { xyz: Vec3([t.x, t.y, t.z]), rpy: Vec3([roll, pitch, yaw]) }
}

/// A link's inertia as mass, centre of mass and inertia tensor about it, in the link frame.
struct MassPart {
    mass_kg: f64,
    com_m: Vector3<f64>,
    inertia: Matrix3<f64>,
}

impl MassPart {
    /// `inertial` seen from a frame in which the link frame sits at `link_in_frame`.
    fn new(inertial: &Inertial, link_in_frame: &Isometry3<f64>) -> MassPart {
        let i = &inertial.inertia;
        let principal = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        let inertial_in_frame = link_in_frame * pose_to_isometry(&inertial.origin);
        let r = inertial_in_frame.rotation.to_rotation_matrix().into_inner();
        MassPart {
            mass_kg: inertial.mass.value,
            com_m: inertial_in_frame.translation.vector,
            inertia: r * principal * r.transpose(),
        }
    }

    /// Both parts as one rigid body (the parallel-axis theorem about the joint centre of mass).
    fn combined(&self, other: &MassPart) -> MassPart {
        let mass_kg = self.mass_kg + other.mass_kg;
        if mass_kg <= 0.0 {
            return MassPart { mass_kg: 0.0, com_m: Vector3::zeros(), inertia: self.inertia + other.inertia };
        }
        let com_m = (self.com_m * self.mass_kg + other.com_m * other.mass_kg) / mass_kg;
        let shifted = |part: &MassPart| {
            let d = part.com_m - com_m;
            part.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * part.mass_kg
        };
        MassPart { mass_kg, com_m, inertia: shifted(self) + shifted(other) }
    }

    fn to_inertial(&self) -> Inertial {
        let m = &self.inertia;
        let mut inertial = Inertial::default();
        inertial.origin.xyz = Vec3([self.com_m.x, self.com_m.y, self.com_m.z]);
        inertial.mass.value = self.mass_kg;
        inertial.inertia =
            Inertia { ixx: m[(0, 0)], ixy: m[(0, 1)], ixz: m[(0, 2)], iyy: m[(1, 1)], iyz: m[(1, 2)], izz: m[(2, 2)] };
        inertial
    }
}

/// Fuses every link held by a fixed joint into its parent, repeatedly, until no fixed joint is
/// left; returns the fused links with their frames in the links that now carry them, or which
/// fixed joint names a link the URDF does not have.
pub fn fuse_fixed_links(robot: &mut Robot) -> Result<Vec<FusedLink>, String> {
    let mut fused: Vec<FusedLink> = Vec::new();
    while let Some(joint_index) = robot.joints.iter().position(|j| matches!(j.joint_type, JointType::Fixed)) {
        let joint = robot.joints.remove(joint_index);
        let (parent_name, child_name) = (joint.parent.link, joint.child.link);
        let child_in_parent = pose_to_isometry(&joint.origin);
        let missing = |link: &str| format!("fixed joint `{}` names link `{link}`, which the URDF lacks", joint.name);
        let child_index = robot.links.iter().position(|l| l.name == child_name).ok_or_else(|| missing(&child_name))?;
        let child = robot.links.remove(child_index);
        let parent = robot.links.iter_mut().find(|l| l.name == parent_name).ok_or_else(|| missing(&parent_name))?;

        let mass = MassPart::new(&parent.inertial, &Isometry3::identity())
            .combined(&MassPart::new(&child.inertial, &child_in_parent));
        parent.inertial = mass.to_inertial();
        for mut collision in child.collision {
            collision.origin = isometry_to_pose(&(child_in_parent * pose_to_isometry(&collision.origin)));
            parent.collision.push(collision);
        }
        for mut visual in child.visual {
            visual.origin = isometry_to_pose(&(child_in_parent * pose_to_isometry(&visual.origin)));
            parent.visual.push(visual);
        }
        for j in robot.joints.iter_mut().filter(|j| j.parent.link == child_name) {
            j.parent.link = parent_name.clone();
            j.origin = isometry_to_pose(&(child_in_parent * pose_to_isometry(&j.origin)));
        }
        for earlier in fused.iter_mut().filter(|f| f.into == child_name) {
            earlier.into = parent_name.clone();
            earlier.offset = child_in_parent * earlier.offset;
        }
        fused.push(FusedLink { name: child_name, into: parent_name, offset: child_in_parent });
    }
    Ok(fused)
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    const TWO_BOXES: &str = r#"<robot name="t">
      <link name="base"/>
      <joint name="swing" type="revolute"><parent link="base"/><child link="a"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="a"><inertial><origin xyz="0.1 0 0"/><mass value="2"/>
        <inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="weld" type="fixed"><parent link="a"/><child link="b"/>
        <origin xyz="0 0.2 0" rpy="0 0 1.5707963267948966"/></joint>
      <link name="b"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
        <inertia ixx="0.004" iyy="0.005" izz="0.006" ixy="0" ixz="0" iyz="0"/></inertial>
        <collision><origin xyz="0.05 0 0"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
      <joint name="weld2" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0 0 0.3"/></joint>
      <link name="tip"/>
      <joint name="slide" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0 0 0.1"/>
        <axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
      <link name="c"><inertial><mass value="0.5"/>
        <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
    </robot>"#;

    #[wasm_bindgen_test(unsupported = test)]
    fn fixed_children_become_part_of_their_parent() {
        let mut robot = rapier3d_urdf::urdf_rs::read_from_string(TWO_BOXES).unwrap();
        let fused = fuse_fixed_links(&mut robot).unwrap();
        let names: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(names, ["base", "a", "c"]);
        assert!(robot.joints.iter().all(|j| !matches!(j.joint_type, JointType::Fixed)));

        // b's centre of mass: (0, 0.2, 0) + Rz(90°)·(0.1, 0, 0) = (0, 0.3, 0) in a's frame.
        let a = &robot.links[1].inertial;
        assert!((a.mass.value - 3.0).abs() < 1e-12);
        let com = Vector3::new(a.origin.xyz[0], a.origin.xyz[1], a.origin.xyz[2]);
        assert!((com - Vector3::new(0.2 / 3.0, 0.1, 0.0)).norm() < 1e-12, "{com:?}");
        // About z through the joint centre of mass: the own z inertias plus m·(dx² + dy²).
        let d_a = Vector3::new(0.1, 0.0, 0.0) - com;
        let d_b = Vector3::new(0.0, 0.3, 0.0) - com;
        let izz = 0.03 + 0.006 + 2.0 * (d_a.x.powi(2) + d_a.y.powi(2)) + (d_b.x.powi(2) + d_b.y.powi(2));
        assert!((a.inertia.izz - izz).abs() < 1e-12, "{} vs {izz}", a.inertia.izz);
        // b's x axis lies along a's y: its ixx (0.004) is now about a's y axis.
        assert!(
            (a.inertia.iyy - (0.02 + 0.004 + 2.0 * (d_a.x.powi(2) + d_a.z.powi(2)) + (d_b.x.powi(2) + d_b.z.powi(2))))
                .abs()
                < 1e-12
        );
        assert!(a.inertia.ixy.abs() > 1e-6, "the offset centres of mass couple x and y");

        // b's collision box and its prismatic child moved into a's frame.
        let box_at = pose_to_isometry(&robot.links[1].collision[0].origin).translation.vector;
        assert!((box_at - Vector3::new(0.0, 0.25, 0.0)).norm() < 1e-12, "{box_at:?}");
        let slide = robot.joints.iter().find(|j| j.name == "slide").unwrap();
        assert_eq!(slide.parent.link, "a");
        let slide_at = pose_to_isometry(&slide.origin);
        assert!((slide_at.translation.vector - Vector3::new(0.0, 0.2, 0.1)).norm() < 1e-12);
        assert!((slide_at.rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);

        // tip went into b, then b into a: tip's frame is found in a.
        let tip = fused.iter().find(|f| f.name == "tip").unwrap();
        assert_eq!(tip.into, "a");
        assert!((tip.offset.translation.vector - Vector3::new(0.0, 0.2, 0.3)).norm() < 1e-12);
        let b = fused.iter().find(|f| f.name == "b").unwrap();
        assert_eq!((b.into.as_str(), b.offset.translation.vector), ("a", Vector3::new(0.0, 0.2, 0.0)));

        // A fixed joint to a link that is not there is an error that names both.
        let broken = TWO_BOXES.replace(r#"<child link="tip"/>"#, r#"<child link="tool"/>"#);
        let mut robot = rapier3d_urdf::urdf_rs::read_from_string(&broken).unwrap();
        let error = fuse_fixed_links(&mut robot).unwrap_err();
        assert!(error.contains("`weld2`") && error.contains("`tool`"), "{error}");
    }
}
