//! A face on the GPU: positions and normals rewritten every frame, fixed vertex colours, one
//! index range and surface look per material, and the triangle edges for the wireframe.

use std::collections::BTreeSet;

use bytemuck::{Pod, Zeroable};
use facetalk_core::Mesh;
use wgpu::util::DeviceExt;

use super::ViewUniform;
use super::look::SurfaceLook;

/// The per-material uniform block of `face.wgsl`, with the material's constant terms of the
/// shading precomputed (see `Surface` there).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SurfaceUniform {
    base_color: [f32; 4],
    wrap: [f32; 4],
    diffuse_scale: [f32; 4],
    spec: [f32; 4],
}

impl From<SurfaceLook> for SurfaceUniform {
    fn from(look: SurfaceLook) -> Self {
        let scale = |wrap: f32| look.occlusion / (1.0 + wrap);
        let a = look.roughness * look.roughness;
        let a2 = a * a;
        let k = (look.roughness + 1.0) * (look.roughness + 1.0) / 8.0;
        Self {
            base_color: look.base_color,
            wrap: [look.wrap[0], look.wrap[1], look.wrap[2], look.occlusion],
            diffuse_scale: [
                scale(look.wrap[0]),
                scale(look.wrap[1]),
                scale(look.wrap[2]),
                0.0,
            ],
            spec: [
                a2 - 1.0,
                look.f0,
                look.specular * a2 / (4.0 * std::f32::consts::PI),
                k,
            ],
        }
    }
}

/// The triangles of one material.
struct Part {
    indices: std::ops::Range<u32>,
    surface: wgpu::BindGroup,
}

/// A mesh's GPU buffers (see the module doc).
pub struct GpuFace {
    vertices: wgpu::Buffer,
    colors: wgpu::Buffer,
    indices: wgpu::Buffer,
    edges: wgpu::Buffer,
    edge_count: u32,
    parts: Vec<Part>,
    view_buffer: wgpu::Buffer,
    view_group: wgpu::BindGroup,
    vertex_count: usize,
}

impl GpuFace {
    /// Uploads `mesh` at its rest pose.
    pub(super) fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        surface_layout: &wgpu::BindGroupLayout,
        mesh: &Mesh,
    ) -> Self {
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("face vertices"),
            contents: &interleave(&mesh.positions, &mesh.normals),
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        });
        let white = vec![[1.0f32; 4]; mesh.vertex_count()];
        let colors = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("face colours"),
            contents: bytemuck::cast_slice(mesh.colors.as_deref().unwrap_or(&white)),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let mut all = Vec::new();
        let mut parts = Vec::new();
        for submesh in &mesh.submeshes {
            let start = all.len() as u32;
            all.extend(front_to_back(&mesh.positions, &submesh.indices));
            let look = mesh
                .materials
                .get(submesh.material)
                .map(SurfaceLook::for_material)
                .unwrap_or_else(|| {
                    SurfaceLook::for_material(&facetalk_core::Material::new(
                        "default", [0.8; 4], 0.5,
                    ))
                });
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("surface"),
                contents: bytemuck::bytes_of(&SurfaceUniform::from(look)),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let surface = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("surface"),
                layout: surface_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffer.as_entire_binding(),
                }],
            });
            parts.push(Part {
                indices: start..all.len() as u32,
                surface,
            });
        }
        // An empty buffer cannot be bound: keep at least one (unused) index.
        let index_data = if all.is_empty() { vec![0] } else { all };
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("face indices"),
            contents: bytemuck::cast_slice(&index_data),
            usage: wgpu::BufferUsages::INDEX,
        });
        let edge_list = edges(mesh);
        let edge_count = edge_list.len() as u32;
        let edge_data = if edge_list.is_empty() {
            vec![0]
        } else {
            edge_list
        };
        let edges = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("face edges"),
            contents: bytemuck::cast_slice(&edge_data),
            usage: wgpu::BufferUsages::INDEX,
        });
        let view_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("view"),
            size: std::mem::size_of::<ViewUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("view"),
            layout: view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: view_buffer.as_entire_binding(),
            }],
        });
        Self {
            vertices,
            colors,
            indices,
            edges,
            edge_count,
            parts,
            view_buffer,
            view_group,
            vertex_count: mesh.vertex_count(),
        }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Replaces the positions and normals (one per vertex each; extra entries are ignored,
    /// missing ones keep their previous values).
    pub fn update_pose(&self, queue: &wgpu::Queue, positions: &[[f32; 3]], normals: &[[f32; 3]]) {
        let n = positions.len().min(normals.len()).min(self.vertex_count);
        if n > 0 {
            queue.write_buffer(
                &self.vertices,
                0,
                &interleave(&positions[..n], &normals[..n]),
            );
        }
    }

    pub(super) fn view_buffer(&self) -> &wgpu::Buffer {
        &self.view_buffer
    }

    pub(super) fn draw(&self, pass: &mut wgpu::RenderPass<'_>, pipeline: &wgpu::RenderPipeline) {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.view_group, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_vertex_buffer(1, self.colors.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        for part in &self.parts {
            if part.indices.is_empty() {
                continue;
            }
            pass.set_bind_group(1, &part.surface, &[]);
            pass.draw_indexed(part.indices.clone(), 0, 0..1);
        }
    }

    pub(super) fn draw_edges(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        pipeline: &wgpu::RenderPipeline,
    ) {
        if self.edge_count == 0 {
            return;
        }
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.view_group, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.edges.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.edge_count, 0, 0..1);
    }
}

/// `indices`' triangles, nearest first as the default camera sees them (from +z, the way a glTF
/// head faces): with the depth test, the fragments a nearer triangle hides are then rejected
/// before they are shaded. Faces are drawn without back-face culling (inner lips and the mouth
/// show both sides), so otherwise the back of the head is shaded wherever it comes first in the
/// index order; on lavapipe that was about a tenth of the frame. Orbiting keeps the image exact,
/// only less of the saving. The sort is stable, so equal depths keep their order.
fn front_to_back(positions: &[[f32; 3]], indices: &[u32]) -> Vec<u32> {
    let depth = |t: &[u32]| -> f32 {
        t.iter()
            .map(|&i| positions.get(i as usize).map_or(0.0, |p| p[2]))
            .sum()
    };
    let mut triangles: Vec<&[u32]> = indices.chunks(3).collect();
    triangles.sort_by(|a, b| depth(b).total_cmp(&depth(a)));
    triangles.concat()
}

/// Position and normal of each vertex, interleaved as the vertex layout expects.
fn interleave(positions: &[[f32; 3]], normals: &[[f32; 3]]) -> Vec<u8> {
    let data: Vec<[f32; 6]> = positions
        .iter()
        .zip(normals)
        .map(|(p, n)| [p[0], p[1], p[2], n[0], n[1], n[2]])
        .collect();
    bytemuck::cast_slice(&data).to_vec()
}

/// Each triangle edge once, as pairs of vertex indices.
fn edges(mesh: &Mesh) -> Vec<u32> {
    let mut set = BTreeSet::new();
    for [a, b, c] in mesh.triangles() {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            set.insert((u.min(v), u.max(v)));
        }
    }
    set.into_iter().flat_map(|(u, v)| [u, v]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use facetalk_core::Material;

    #[test]
    fn triangles_are_drawn_nearest_first() {
        let positions = [[0., 0., -1.], [1., 0., -1.], [0., 1., 2.], [1., 1., 2.]];
        // A far triangle, a near one, and one in between.
        let indices = [0, 1, 0, 2, 3, 2, 0, 1, 3];
        assert_eq!(
            front_to_back(&positions, &indices),
            [2, 3, 2, 0, 1, 3, 0, 1, 0]
        );
    }

    #[test]
    fn shared_edges_appear_once() {
        let quad = Mesh::from_triangles(
            vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
            vec![0, 1, 2, 0, 2, 3],
            Material::new("skin", [1.0; 4], 0.5),
        )
        .unwrap();
        // Four sides and the diagonal.
        assert_eq!(edges(&quad).len(), 10);
    }
}
