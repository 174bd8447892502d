// PCL 1.13 stage timings on one frame, for benches/bench_pointcloud.py (built by
// benches/build_pcl_bench.sh against Debian's libpcl-dev).
//
//   pcl_stage_timing FRAME.pcd REPS [ICP_TARGET.pcd ICP_SOURCE.pcd]
//
// Same stages and parameters as the manualbot bench: VoxelGrid 5 mm on the raw frame, RANSAC
// plane (1 cm, 1000 iterations, optimized coefficients), ExtractIndices, Euclidean clusters
// (2 cm, min 100) on a KdTree, NormalEstimation r = 3 cm per cluster, VFH per cluster, the
// whole frame, clustering of all finite points, point-to-plane ICP (IterativeClosestPointWithNormals,
// max correspondence 5 cm, 50 iterations) and GeneralizedIterativeClosestPoint from the bare
// clouds (same settings). Prints one line per stage and, last, a JSON object
// with the median milliseconds.
#include <pcl/common/centroid.h>
#include <pcl/features/normal_3d.h>
#include <pcl/features/vfh.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/filter.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/registration/gicp.h>
#include <pcl/registration/icp.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <string>
#include <vector>

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

static double median_ms(int reps, const std::function<void()>& f) {
  f();  // warm-up
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    auto a = std::chrono::steady_clock::now();
    f();
    auto b = std::chrono::steady_clock::now();
    t.push_back(std::chrono::duration<double, std::milli>(b - a).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

struct Stages {
  Cloud::Ptr voxel{new Cloud}, objects{new Cloud};
  std::vector<Cloud::Ptr> clusters;
  std::vector<pcl::PointCloud<pcl::Normal>::Ptr> normals;
};

static void voxelize(const Cloud::Ptr& in, Cloud::Ptr& out) {
  pcl::VoxelGrid<pcl::PointXYZ> vg;
  vg.setInputCloud(in);
  vg.setLeafSize(0.005f, 0.005f, 0.005f);
  vg.filter(*out);
}

static pcl::PointIndices::Ptr plane(const Cloud::Ptr& in) {
  pcl::SACSegmentation<pcl::PointXYZ> seg;
  seg.setOptimizeCoefficients(true);
  seg.setModelType(pcl::SACMODEL_PLANE);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setDistanceThreshold(0.01);
  seg.setMaxIterations(1000);
  seg.setInputCloud(in);
  pcl::PointIndices::Ptr inl(new pcl::PointIndices);
  pcl::ModelCoefficients coef;
  seg.segment(*inl, coef);
  return inl;
}

static std::vector<pcl::PointIndices> cluster(const Cloud::Ptr& in) {
  pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
  tree->setInputCloud(in);
  pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
  ec.setClusterTolerance(0.02);
  ec.setMinClusterSize(100);
  ec.setMaxClusterSize(10000000);
  ec.setSearchMethod(tree);
  ec.setInputCloud(in);
  std::vector<pcl::PointIndices> out;
  ec.extract(out);
  return out;
}

static pcl::PointCloud<pcl::Normal>::Ptr normals(const Cloud::Ptr& c) {
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(c);
  ne.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
  ne.setRadiusSearch(0.03);
  ne.setViewPoint(0, 0, 0);
  pcl::PointCloud<pcl::Normal>::Ptr n(new pcl::PointCloud<pcl::Normal>);
  ne.compute(*n);
  return n;
}

static void vfh(const Cloud::Ptr& c, const pcl::PointCloud<pcl::Normal>::Ptr& n) {
  pcl::VFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::VFHSignature308> v;
  v.setInputCloud(c);
  v.setInputNormals(n);
  v.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
  pcl::PointCloud<pcl::VFHSignature308> out;
  v.compute(out);
}

static void run_frame(const Cloud::Ptr& raw, Stages& s, bool features) {
  voxelize(raw, s.voxel);
  auto inl = plane(s.voxel);
  pcl::ExtractIndices<pcl::PointXYZ> ex;
  ex.setInputCloud(s.voxel);
  ex.setIndices(inl);
  ex.setNegative(true);
  ex.filter(*s.objects);
  auto cl = cluster(s.objects);
  s.clusters.clear();
  for (auto& ci : cl) {
    Cloud::Ptr c(new Cloud);
    pcl::copyPointCloud(*s.objects, ci, *c);
    s.clusters.push_back(c);
  }
  if (features) {
    s.normals.clear();
    for (auto& c : s.clusters) {
      s.normals.push_back(normals(c));
      vfh(c, s.normals.back());
    }
  }
}

static pcl::PointCloud<pcl::PointNormal>::Ptr with_normals(const Cloud::Ptr& c) {
  auto n = normals(c);
  pcl::PointCloud<pcl::PointNormal>::Ptr out(new pcl::PointCloud<pcl::PointNormal>);
  pcl::concatenateFields(*c, *n, *out);
  return out;
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s FRAME.pcd REPS [ICP_TARGET.pcd ICP_SOURCE.pcd]\n", argv[0]);
    return 2;
  }
  const int reps = std::max(1, std::atoi(argv[2]));
  Cloud::Ptr raw(new Cloud);
  if (pcl::io::loadPCDFile(argv[1], *raw) != 0) return 1;
  Cloud::Ptr finite(new Cloud);
  pcl::Indices keep;
  pcl::removeNaNFromPointCloud(*raw, *finite, keep);
  Stages s;
  run_frame(raw, s, true);
  std::map<std::string, double> ms;
  ms["voxel"] = median_ms(reps, [&] { Cloud::Ptr o(new Cloud); voxelize(raw, o); });
  ms["plane"] = median_ms(reps, [&] { plane(s.voxel); });
  ms["cluster"] = median_ms(reps, [&] { cluster(s.objects); });
  ms["normals"] = median_ms(reps, [&] { for (auto& c : s.clusters) normals(c); });
  ms["vfh"] = median_ms(reps, [&] { for (size_t i = 0; i < s.clusters.size(); ++i) vfh(s.clusters[i], s.normals[i]); });
  ms["frame"] = median_ms(reps, [&] { Stages t; run_frame(raw, t, true); });
  ms["cluster_full"] = median_ms(1, [&] { cluster(finite); });
  if (argc >= 5) {
    Cloud::Ptr tgt(new Cloud), src(new Cloud);
    if (pcl::io::loadPCDFile(argv[3], *tgt) == 0 && pcl::io::loadPCDFile(argv[4], *src) == 0) {
      auto tn = with_normals(tgt);
      auto sn = with_normals(src);
      ms["icp"] = median_ms(reps, [&] {
        pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal> icp;
        icp.setInputSource(sn);
        icp.setInputTarget(tn);
        icp.setMaxCorrespondenceDistance(0.05);
        icp.setMaximumIterations(50);
        icp.setTransformationEpsilon(1e-8);
        pcl::PointCloud<pcl::PointNormal> aligned;
        icp.align(aligned);
      });
      // generalized ICP from the bare clouds (it estimates both clouds' covariances)
      ms["gicp"] = median_ms(reps, [&] {
        pcl::GeneralizedIterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> gicp;
        gicp.setInputSource(src);
        gicp.setInputTarget(tgt);
        gicp.setMaxCorrespondenceDistance(0.05);
        gicp.setMaximumIterations(50);
        gicp.setTransformationEpsilon(1e-8);
        Cloud aligned;
        gicp.align(aligned);
      });
    }
  }
  std::printf("voxels %zu, objects %zu, clusters %zu\n", s.voxel->size(), s.objects->size(), s.clusters.size());
  std::string json = "{";
  for (auto& [k, v] : ms) {
    std::printf("%-14s %10.3f ms\n", k.c_str(), v);
    json += (json.size() > 1 ? ", \"" : "\"") + k + "\": " + std::to_string(v);
  }
  std::printf("%s}\n", json.c_str());
  return 0;
}
