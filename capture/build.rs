//! Build script: with the `vicon` feature, runs bindgen over the VICON DataStream SDK's C API
//! header and links `libViconDataStreamSDK_C`, both found through `VICON_DATASTREAM_SDK_DIR`
//! (`include/CClient.h`, `lib/libViconDataStreamSDK_C.so`; `scripts/build-vicon-sdk` makes it).
//! Without the feature it does nothing.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "vicon")]
    vicon::generate();
}

#[cfg(feature = "vicon")]
mod vicon {
    use std::path::PathBuf;

    const HOW: &str = "run scripts/build-vicon-sdk and export the VICON_DATASTREAM_SDK_DIR=... line \
                       it prints (an SDK directory with include/CClient.h and \
                       lib/libViconDataStreamSDK_C.so), or build without --features vicon";

    pub fn generate() {
        println!("cargo:rerun-if-env-changed=VICON_DATASTREAM_SDK_DIR");
        let Some(dir) = std::env::var_os("VICON_DATASTREAM_SDK_DIR").map(PathBuf::from) else {
            panic!("the `vicon` feature needs VICON_DATASTREAM_SDK_DIR, which is not set: {HOW}");
        };
        let include = dir.join("include");
        let lib = dir.join("lib");
        let header = include.join("CClient.h");
        if !header.is_file() {
            panic!("VICON_DATASTREAM_SDK_DIR={}: no {}: {HOW}", dir.display(), header.display());
        }
        if !lib.join("libViconDataStreamSDK_C.so").is_file() {
            panic!(
                "VICON_DATASTREAM_SDK_DIR={}: no lib/libViconDataStreamSDK_C.so: {HOW}",
                dir.display()
            );
        }
        println!("cargo:rerun-if-changed={}", header.display());
        println!("cargo:rerun-if-changed={}", include.join("CTypeDefs.h").display());
        let bindings = bindgen::Builder::default()
            .header(header.to_string_lossy())
            .clang_arg(format!("-I{}", include.display()))
            .allowlist_function("Client_.*")
            .allowlist_type("COutput_.*|CResult|CStreamMode|CDirection|CTimecodeStandard")
            .allowlist_var("CSuccess")
            .default_enum_style(bindgen::EnumVariation::ModuleConsts)
            .layout_tests(true)
            .derive_default(true)
            // The header's comments hold C# and C++ snippets that rustdoc would run as doctests.
            .generate_comments(false)
            .generate()
            .unwrap_or_else(|e| panic!("bindgen over {}: {e}", header.display()));
        let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
        bindings
            .write_to_file(out.join("vicon_sdk.rs"))
            .unwrap_or_else(|e| panic!("writing the VICON bindings to {}: {e}", out.display()));
        println!("cargo:rustc-link-search=native={}", lib.display());
        println!("cargo:rustc-link-lib=dylib=ViconDataStreamSDK_C");
        // Tests and benches of this crate find the library without LD_LIBRARY_PATH.
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
