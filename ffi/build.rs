//! Gives `libigloo.so` its ELF SONAME, `libigloo.so.MAJOR`, from the crate version.
//!
//! A host linked against the library records the SONAME, not the file name, so it loads
//! `libigloo.so.MAJOR` at run time: any minor or patch release installed under that name
//! serves it (a minor only adds), and a new major, which may break the ABI, is a different file
//! that an old host never picks up. `ffi/install.sh` installs the file as
//! `libigloo.so.MAJOR.MINOR.PATCH` with the links `libigloo.so.MAJOR` and `libigloo.so`.

fn main() {
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    // ELF platforms whose linkers take `-soname`; Mach-O and PE name their libraries otherwise.
    if matches!(
        os.as_str(),
        "linux" | "android" | "freebsd" | "netbsd" | "openbsd" | "dragonfly" | "illumos"
    ) {
        let major = env!("CARGO_PKG_VERSION_MAJOR");
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libigloo.so.{major}");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
