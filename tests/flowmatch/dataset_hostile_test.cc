// Hostile demonstration files that are valid HDF5: each must be a std::runtime_error naming the
// file and the field, found before anything large is allocated. (fuzz/dataset_fuzz.cc generates
// such files at random; these are the cases it is built around, fixed.)
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "flowmatch/dataset.h"
#include "tests/support/scratch.h"

namespace fm = symflow::fm;

namespace {

// A valid file of one episode (3 steps) with observations (a, b, c) and actions (l, r).
std::string valid_file(const std::string& name) {
  fm::DemoDataset ds;
  ds.task = "unit";
  ds.variant = "default";
  ds.obs_names = {"a", "b", "c"};
  ds.act_names = {"l", "r"};
  ds.obs_reflection = {{1, 0, 2}, {1, 1, -1}};
  ds.act_reflection = {{1, 0}, {1, 1}};
  fm::Episode e;
  e.length = 3;
  e.obs.assign(9, 0.5f);
  e.actions.assign(6, -0.25f);
  ds.episodes.push_back(e);
  const std::string path = symflow::test::scratch_path(name);
  fm::write_dataset(ds, path);
  return path;
}

// Opens `path` read-write and applies `edit` to the root group.
template <class F>
void edit_file(const std::string& path, F edit) {
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  edit(f);
  H5Fclose(f);
}

// Replaces the integer attribute `name` of `loc` by a 1-D int64 attribute holding `v`.
void replace_int_attr(hid_t loc, const char* name, const std::vector<int64_t>& v) {
  H5Adelete(loc, name);
  hsize_t n = v.size();
  hid_t space = H5Screate_simple(1, &n, nullptr);
  hid_t a = H5Acreate2(loc, name, H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, H5T_NATIVE_INT64, v.data());
  H5Aclose(a);
  H5Sclose(space);
}

std::string load_error(const std::string& path) {
  try {
    fm::load_dataset(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(DatasetHostile, ThePlainFileLoads) {
  const std::string path = valid_file("plain.h5");
  EXPECT_EQ(load_error(path), "");
  EXPECT_EQ(fm::load_dataset(path).episodes.at(0).length, 3);
}

TEST(DatasetHostile, PermutationEntryBeyondIntIsNotTruncatedIntoAValidIndex) {
  // int(4294967296) == 0: the perm (1, 2^32, 2) was read as the valid (1, 0, 2), a reflection
  // the file never held.
  const std::string path = valid_file("perm64.h5");
  edit_file(path, [](hid_t f) {
    replace_int_attr(f, "obs_perm", {int64_t(1), (int64_t(1) << 32), int64_t(2)});
  });
  const std::string e = load_error(path);
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_NE(e.find("/obs_perm"), std::string::npos) << e;
  EXPECT_NE(e.find("4294967296"), std::string::npos) << e;
}

TEST(DatasetHostile, AReflectionThatIsNotAnInvolutionIsRefused) {
  const std::string path = valid_file("cycle.h5");
  edit_file(path, [](hid_t f) { replace_int_attr(f, "obs_perm", {1, 2, 0}); });
  const std::string e = load_error(path);
  EXPECT_NE(e.find("/obs_perm, /obs_sign: is not an involution"), std::string::npos) << e;
  // A swap whose two signs differ squares to -1 on both entries.
  const std::string path2 = valid_file("signs.h5");
  edit_file(path2, [](hid_t f) { replace_int_attr(f, "act_sign", {1, -1}); });
  const std::string e2 = load_error(path2);
  EXPECT_NE(e2.find("/act_perm, /act_sign: is not an involution"), std::string::npos) << e2;
}

TEST(DatasetHostile, AHugeExtentThatWasNeverWrittenIsRefusedBeforeAllocating) {
  // A chunked dataset may declare 2^40 rows without storing any (the old loader allocated
  // 2^40 x 3 floats, 12 TiB, to read the fill values).
  const std::string path = valid_file("huge.h5");
  edit_file(path, [](hid_t f) {
    H5Ldelete(f, "/data/demo_0/obs", H5P_DEFAULT);
    hsize_t dims[2] = {hsize_t(1) << 40, 3}, chunk[2] = {16, 3};
    hid_t space = H5Screate_simple(2, dims, nullptr);
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 2, chunk);
    hid_t d =
        H5Dcreate2(f, "/data/demo_0/obs", H5T_IEEE_F32LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    H5Dclose(d);
    H5Pclose(dcpl);
    H5Sclose(space);
  });
  const std::string e = load_error(path);
  EXPECT_NE(e.find("/data/demo_0/obs"), std::string::npos) << e;
  EXPECT_NE(e.find("more than"), std::string::npos) << e;
  // Within the value limit but unwritten: refused by its storage size.
  const std::string path2 = valid_file("unwritten.h5");
  edit_file(path2, [](hid_t f) {
    H5Ldelete(f, "/data/demo_0/actions", H5P_DEFAULT);
    hsize_t dims[2] = {3, 2};
    hid_t space = H5Screate_simple(2, dims, nullptr);
    hid_t d = H5Dcreate2(f, "/data/demo_0/actions", H5T_IEEE_F32LE, space, H5P_DEFAULT, H5P_DEFAULT,
                         H5P_DEFAULT);
    H5Dclose(d);
    H5Sclose(space);
  });
  const std::string e2 = load_error(path2);
  EXPECT_NE(e2.find("/data/demo_0/actions"), std::string::npos) << e2;
  EXPECT_NE(e2.find("never written"), std::string::npos) << e2;
}

TEST(DatasetHostile, AnAttributeWithANullDataspaceIsNamed) {
  const std::string path = valid_file("null.h5");
  edit_file(path, [](hid_t f) {
    H5Adelete(f, "format_version");
    hid_t space = H5Screate(H5S_NULL);
    hid_t a = H5Acreate2(f, "format_version", H5T_STD_I32LE, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Aclose(a);
    H5Sclose(space);
  });
  const std::string e = load_error(path);
  EXPECT_NE(e.find("/format_version: has no value"), std::string::npos) << e;
}

}  // namespace
