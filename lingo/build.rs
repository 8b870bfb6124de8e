//! Build script: with the `vicon` feature, lets the `lingo` binary find
//! `libViconDataStreamSDK_C.so` in `$VICON_DATASTREAM_SDK_DIR/lib` without LD_LIBRARY_PATH
//! (an rpath; lingo-capture's build script checks the directory and links the library).

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=VICON_DATASTREAM_SDK_DIR");
    if std::env::var_os("CARGO_FEATURE_VICON").is_some()
        && let Some(dir) = std::env::var_os("VICON_DATASTREAM_SDK_DIR")
    {
        let lib = std::path::Path::new(&dir).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
