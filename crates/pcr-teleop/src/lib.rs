//! The sans-IO teleoperation core: input mapping, deadman and clutch state machine, SE(3) velocity integration, gripper cable mapping and the safety gate.
