//! Readers and writers for every file a biplane study is made of. Each loader says which
//! coordinate convention it produces (CT loaders: DICOM LPS millimetres) and returns
//! [`LoadError`] naming the file and the problem; none panics on bad input.

pub mod atomic;
pub mod autoscoper;
pub mod autoscoper_frame;
pub mod autoscoper_poses;
pub mod autoscoper_trial;
pub mod autoscoper_volume;
pub mod bone_roles;
pub mod calibration;
pub mod cine;
pub mod dicom_frames;
pub(crate) mod dicom_lengths;
pub mod dicom_series;
pub mod frames;
pub mod image_sequence;
pub mod info;
pub mod label_names;
pub mod labels;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod open;
pub mod paths;
pub mod pose_csv;
pub(crate) mod raw_voxels;
pub mod slicer_segmentation;
pub mod study_assembly;
pub mod study_file;
pub mod tiff_stack;
pub mod tra;
pub mod video;
pub mod volume;
pub mod xmalab;
pub mod xmalab_points;
pub mod xmalab_points3d;

pub use crate::error::LoadError;
