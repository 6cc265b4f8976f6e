pub mod data;
pub mod independent;
