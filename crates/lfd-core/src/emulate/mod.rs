//! The emulate tier: a reward learnt by inverse optimal control and a receding-horizon MPC that
//! plans with it around new obstacles.

pub mod ioc;
