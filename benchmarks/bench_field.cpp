// Micro-benchmarks of the world models: CylinderForest queries at fixed density and at fixed
// area, VoxelEsdf full rebuild, trilinear queries and recentring.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include <understory/field/cylinder_forest.hpp>
#include <understory/field/voxel_esdf.hpp>

namespace {

using understory::CylinderForest;
using understory::Trunk;
using understory::VoxelEsdf;

std::vector<Trunk<double>> uniform_trunks(int n, double side_m, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> xy(0.0, side_m), radius(0.1, 0.4), height(8.0, 25.0);
  std::vector<Trunk<double>> trunks(static_cast<std::size_t>(n));
  for (Trunk<double>& t : trunks) {
    t.center = Eigen::Vector2d(xy(rng), xy(rng));
    t.radius = radius(rng);
    t.base = -1.0;
    t.top = height(rng);
  }
  return trunks;
}

constexpr int kPoints = 4096;  // query points cycled through (power of two)

// Points along a random walk with 0.3 m steps (a trajectory's sample spacing): the access
// pattern of the planner, which queries near its previous query.
std::vector<Eigen::Vector3d> walk_points(double side_m, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> step(0.0, 0.3);
  std::vector<Eigen::Vector3d> pts;
  Eigen::Vector3d p(side_m / 2, side_m / 2, 2.0);
  for (int i = 0; i < kPoints; ++i) {
    p += Eigen::Vector3d(step(rng), step(rng), 0.3 * step(rng));
    p.x() = std::min(std::max(p.x(), 0.0), side_m);
    p.y() = std::min(std::max(p.y(), 0.0), side_m);
    p.z() = std::min(std::max(p.z(), 0.5), 6.0);
    pts.push_back(p);
  }
  return pts;
}

// Points uniform over the whole forest: cache-cold grid and trunk lookups for big forests.
std::vector<Eigen::Vector3d> scattered_points(double side_m, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> xy(0.0, side_m), z(0.5, 6.0);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < kPoints; ++i) pts.emplace_back(xy(rng), xy(rng), z(rng));
  return pts;
}

// Arguments: trunk count, side (m), 0 = walk / 1 = scattered points, ground plane 0/1.
// With a ground plane at z = 0 the search often stops at the first ring (the ground is
// nearer than any unvisited trunk); without it every query must find its nearest trunk.
void BM_ForestQueryGradient(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const double side = static_cast<double>(state.range(1));
  CylinderForest<double>::Params params;
  if (state.range(3) != 0) params.ground_height = 0.0;
  const CylinderForest<double> forest(uniform_trunks(n, side, 1), params);
  const auto pts = state.range(2) == 0 ? walk_points(side, 2) : scattered_points(side, 2);
  Eigen::Vector3d g;
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(forest(pts[i], &g));
    benchmark::DoNotOptimize(g);
    i = (i + 1) & (kPoints - 1);
  }
  state.counters["cell_m"] = forest.cell_size();
  state.counters["MB"] = static_cast<double>(forest.memory_bytes()) / 1e6;
}
// Fixed density (0.1 trunk/m^2, a dense stand): 100 trunks on a 32 m square vs 100,000 on
// 1 km^2. Fixed area: 100 vs 100,000 trunks on 1 km^2.
BENCHMARK(BM_ForestQueryGradient)
    ->ArgNames({"trunks", "side_m", "scattered", "ground"})
    ->Args({100, 32, 0, 0})
    ->Args({100000, 1000, 0, 0})
    ->Args({100000, 1000, 1, 0})
    ->Args({100, 1000, 0, 0})
    ->Args({100, 1000, 1, 0})
    ->Args({100, 32, 0, 1})
    ->Args({100000, 1000, 0, 1})
    ->Args({100000, 1000, 1, 1});

void BM_ForestQueryHessian(benchmark::State& state) {
  const CylinderForest<double> forest(uniform_trunks(100000, 1000.0, 1));
  const auto pts = walk_points(1000.0, 2);
  Eigen::Vector3d g;
  Eigen::Matrix3d h;
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(forest(pts[i], &g, &h));
    benchmark::DoNotOptimize(h);
    i = (i + 1) & (kPoints - 1);
  }
}
BENCHMARK(BM_ForestQueryHessian);

// Construction of a 100,000-trunk forest on 1 km^2 (hash grid with padded, sorted cell lists).
void BM_ForestBuild(benchmark::State& state) {
  const auto trunks = uniform_trunks(static_cast<int>(state.range(0)), 1000.0, 1);
  for (auto _ : state) {
    const CylinderForest<double> forest(trunks);
    benchmark::DoNotOptimize(forest.cell_size());
    state.counters["MB"] = static_cast<double>(forest.memory_bytes()) / 1e6;
  }
}
BENCHMARK(BM_ForestBuild)->Arg(100000)->Unit(benchmark::kMillisecond);

// The sim's local map: a 10 x 10 x 4.5 m window at 0.1 m (450,000 voxels) holding trunks
// (dense stand, 0.1 trunk/m^2) voxelised as full columns, plus ground returns at z = 0.
VoxelEsdf<double> forest_window() {
  VoxelEsdf<double>::Params p;
  p.origin = Eigen::Vector3d(0, 0, -0.5);
  p.resolution = 0.1;
  p.size = Eigen::Vector3i(100, 100, 45);
  VoxelEsdf<double> esdf(p);
  for (const Trunk<double>& t : uniform_trunks(10, 10.0, 3)) {
    for (int z = 0; z < 45; ++z)
      for (int y = 0; y < 100; ++y)
        for (int x = 0; x < 100; ++x) {
          const Eigen::Vector3d c = esdf.voxel_center(Eigen::Vector3i(x, y, z));
          if ((c.head<2>() - t.center).norm() <= t.radius) esdf.set_occupied({x, y, z});
        }
  }
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x) esdf.set_occupied({x, y, 5});
  return esdf;
}

void BM_EsdfUpdate(benchmark::State& state) {
  VoxelEsdf<double> esdf = forest_window();
  for (auto _ : state) {
    esdf.update();
    benchmark::ClobberMemory();
  }
  state.counters["voxels"] = 450000;
}
BENCHMARK(BM_EsdfUpdate)->Unit(benchmark::kMillisecond);

void BM_EsdfUpdateRandom(benchmark::State& state) {
  // Worst-ish case for the envelope passes: 5% of voxels occupied at random.
  VoxelEsdf<double>::Params p;
  p.size = Eigen::Vector3i(100, 100, 45);
  VoxelEsdf<double> esdf(p);
  std::mt19937_64 rng(4);
  std::bernoulli_distribution occ(0.05);
  for (int z = 0; z < 45; ++z)
    for (int y = 0; y < 100; ++y)
      for (int x = 0; x < 100; ++x)
        if (occ(rng)) esdf.set_occupied({x, y, z});
  for (auto _ : state) {
    esdf.update();
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_EsdfUpdateRandom)->Unit(benchmark::kMillisecond);

std::vector<Eigen::Vector3d> window_points(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> xy(0.0, 10.0), z(-0.5, 4.0);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < kPoints; ++i) pts.emplace_back(xy(rng), xy(rng), z(rng));
  return pts;
}

void BM_EsdfQueryGradient(benchmark::State& state) {
  const VoxelEsdf<double> esdf = [] {
    VoxelEsdf<double> e = forest_window();
    e.update();
    return e;
  }();
  const auto pts = window_points(5);
  Eigen::Vector3d g;
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(esdf(pts[i], &g));
    benchmark::DoNotOptimize(g);
    i = (i + 1) & (kPoints - 1);
  }
}
BENCHMARK(BM_EsdfQueryGradient);

void BM_EsdfQueryHessian(benchmark::State& state) {
  const VoxelEsdf<double> esdf = [] {
    VoxelEsdf<double> e = forest_window();
    e.update();
    return e;
  }();
  const auto pts = window_points(5);
  Eigen::Vector3d g;
  Eigen::Matrix3d h;
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(esdf(pts[i], &g, &h));
    benchmark::DoNotOptimize(h);
    i = (i + 1) & (kPoints - 1);
  }
}
BENCHMARK(BM_EsdfQueryHessian);

void BM_EsdfRecenter(benchmark::State& state) {
  VoxelEsdf<double> esdf = forest_window();
  esdf.update();
  double sign = 1.0;
  for (auto _ : state) {
    // 0.3 m per replan (3 m/s at 10 Hz), back and forth so the window stays populated.
    esdf.recenter(esdf.params().origin + Eigen::Vector3d(0.3 * sign, 0.2 * sign, 0.0));
    sign = -sign;
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_EsdfRecenter)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
