//! Links the system Embree 3 library (`libembree-dev` on Debian/Ubuntu).
//!
//! `EMBREE_LIB_DIR` adds a library search path for an Embree installed elsewhere.

fn main() {
    println!("cargo:rerun-if-env-changed=EMBREE_LIB_DIR");
    if let Ok(dir) = std::env::var("EMBREE_LIB_DIR") {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rustc-link-lib=dylib=embree3");
}
